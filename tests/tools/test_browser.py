"""The recording in Rerun's web viewer, in headless Debian chromium (issue 5).

Records scenarios/hang_still.yaml (the avatar hanging below the ceiling on a spring rope), serves
it with the rerun CLI's web viewer on 127.0.0.1 only, opens it with Playwright driving
/usr/bin/chromium (never a downloaded browser), and checks the screenshot: the rope's colour is
drawn, and the avatar's pixels are below the rope's top (the anchor) -- the world is upright.
The screenshot is kept in artifacts/browser_hang_still.png.
"""
from __future__ import annotations

import importlib.util
import shutil
import subprocess
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]



def _screenshot_tool(repo_root):
    """tools/rerun_screenshot.py, whose viewer start and stop the test shares."""
    spec = importlib.util.spec_from_file_location("rerun_screenshot", repo_root / "tools" / "rerun_screenshot.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _wait_listening(ports, proc, limit=60.0) -> list[str]:
    """Local addresses of the listening sockets on ``ports`` once all are up (ss -ltn)."""
    deadline = time.monotonic() + limit  # a hang guard, not an assertion
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"rerun exited early ({proc.returncode}): {proc.stderr.read()[-800:]}")
        out = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout
        local = [ln.split()[3] for ln in out.splitlines()[1:] if len(ln.split()) > 3]
        found = [a for a in local if any(a.endswith(f":{p}") for p in ports)]
        if all(any(a.endswith(f":{p}") for a in found) for p in ports):
            return found
        time.sleep(0.2)
    pytest.fail(f"rerun did not listen on {ports}")


def _mask(img: np.ndarray, rgb, tol=40) -> np.ndarray:
    return np.all(np.abs(img[..., :3].astype(int) - np.array(rgb)) <= tol, axis=-1)


@pytest.mark.skipif(shutil.which("ss") is None, reason="ss (iproute2) is needed to check the bind address")
def test_web_viewer_draws_the_hanging_avatar_upright(repo_root, artifacts_dir, chromium_path, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    from PIL import Image

    from rope_sim.adapters.rerun_log import AVATAR_COLOR, ROPE_COLORS, RerunObserver
    from rope_sim.core.scenario import load_scenario, run

    rrd = tmp_path / "hang.rrd"
    run(load_scenario(str(repo_root / "scenarios" / "hang_still.yaml")), [RerunObserver.to_file(rrd)])

    tool = _screenshot_tool(repo_root)
    proc, web, grpc, url = tool.serve_viewer_on_loopback(rrd, stderr=subprocess.PIPE)
    shot = artifacts_dir / "browser_hang_still.png"
    try:
        bound = _wait_listening([web, grpc], proc)
        assert bound and all(a.startswith("127.0.0.1:") for a in bound), f"not loopback-only: {bound}"
        with playwright.sync_playwright() as p:
            try:
                browser = p.chromium.launch(executable_path=str(chromium_path), headless=True,
                                            args=tool.CHROMIUM_ARGS)
            except Exception as e:  # noqa: BLE001 - only a browser that cannot start is a skip
                pytest.skip(f"chromium at {chromium_path} could not be started: {e}")
            try:
                page = browser.new_page(viewport={"width": 1600, "height": 900})
                page.goto(url)
                rope_rgb, avatar_rgb = ROPE_COLORS["spring"][:3], AVATAR_COLOR[:3]
                deadline = time.monotonic() + 120.0  # the software rasterizer is slow; hang guard only
                img = None
                while time.monotonic() < deadline:
                    time.sleep(3.0)
                    page.screenshot(path=str(shot))
                    img = np.asarray(Image.open(shot).convert("RGB"))
                    if _mask(img, rope_rgb).sum() > 50 and _mask(img, avatar_rgb).sum() > 50:
                        time.sleep(2.0)  # let the last frames land
                        page.screenshot(path=str(shot))
                        img = np.asarray(Image.open(shot).convert("RGB"))
                        break
            finally:
                browser.close()
    finally:
        tool.stop(proc)

    assert img is not None
    # Only the world view (left part of the window) is examined: the plots use the same colours.
    world = img[:, : int(img.shape[1] * 0.6)]
    rope = _mask(world, ROPE_COLORS["spring"][:3])
    avatar = _mask(world, AVATAR_COLOR[:3])
    assert rope.sum() > 50, f"no rope-coloured pixels in {shot}"
    assert avatar.sum() > 50, f"no avatar-coloured pixels in {shot}"
    ry, rx = np.nonzero(rope)
    ay, ax = np.nonzero(avatar)
    anchor_y = ry.min()  # the top of the rope: its anchor under the ceiling
    assert ay.mean() > anchor_y + 50, "the avatar is not drawn below the anchor: the view is upside down?"
    # hanging straight down: the rope is vertical, above the avatar
    assert abs(np.median(rx) - np.median(ax)) < 20
    assert ry.max() - ry.min() > 100  # a long vertical rope, not a dot
