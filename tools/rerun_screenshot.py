"""Regenerate docs/images/rerun_view.png: the README's picture of the Rerun view.

    .venv/bin/python tools/rerun_screenshot.py [--scenario scenarios/demo_straight.yaml] [--at 4.1]
                                               [--out docs/images/rerun_view.png]

Records the scenario up to ``--at`` simulated seconds (so the viewer, which opens a finished
recording at its last frame, shows that moment: the default is the straight rope wrapped round
the peg mid-swing), serves it with the rerun CLI's web viewer bound to 127.0.0.1 only, and takes
a screenshot with Playwright driving Debian's /usr/bin/chromium (never a downloaded browser;
`bash tools/setup.sh --with-browser` installs it, and set-up turns Rerun's analytics off).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
RENDER_LIMIT_S = 120.0  # the software rasterizer is slow: a hang guard
SETTLE_S = 4.0  # once the rope is drawn, time for the plots and the event log to fill in


def _free_port(taken=()) -> int:
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port not in taken:
            return port


def _rerun_exe() -> str:
    import rerun_cli

    exe = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")  # the binary, not the wrapper
    return exe if os.access(exe, os.X_OK) else shutil.which("rerun")


def serve_viewer_on_loopback(rrd: Path, stderr=subprocess.DEVNULL) -> tuple[subprocess.Popen, int, int, str]:
    """Serve ``rrd`` in the rerun CLI's web viewer, bound to 127.0.0.1 only, in a process group of
    its own (``stop``). Returns (process, web viewer port, gRPC port, the viewer's URL)."""
    web = _free_port()
    grpc = _free_port({web})
    proc = subprocess.Popen([_rerun_exe(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
                             "--port", str(grpc), str(rrd)],
                            stdout=subprocess.DEVNULL, stderr=stderr, stdin=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    return proc, web, grpc, url


def stop(proc: subprocess.Popen) -> None:
    """End a process started by ``serve_viewer_on_loopback`` and its children: SIGTERM, SIGKILL after 10 s."""
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def record(scenario: str, at: float, rrd: Path) -> str:
    """Record ``scenario`` up to ``at`` s; returns the rope type it uses."""
    from rope_sim.adapters.rerun_log import RerunObserver
    from rope_sim.core.scenario import load_scenario, run

    scn = load_scenario(scenario)
    scn = dataclasses.replace(scn, duration=min(at, scn.duration))
    name = Path(scenario).stem
    run(scn, [RerunObserver.to_file(rrd, name=name)])
    return str(scn.params.get("rope.type", "spring"))


def _visible(img: np.ndarray, rgb, tol=40) -> int:
    return int(np.all(np.abs(img[..., :3].astype(int) - np.array(rgb)) <= tol, axis=-1).sum())


def screenshot(rrd: Path, out: Path, rope_type: str, width: int, height: int) -> None:
    from PIL import Image
    from playwright.sync_api import sync_playwright

    from rope_sim.adapters.rerun_log import AVATAR_COLOR, ROPE_COLORS

    proc, _, _, url = serve_viewer_on_loopback(rrd)
    try:
        time.sleep(2.0)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.goto(url)
                deadline = time.monotonic() + RENDER_LIMIT_S
                while True:
                    time.sleep(3.0)
                    page.screenshot(path=str(out))
                    img = np.asarray(Image.open(out).convert("RGB"))
                    if _visible(img, ROPE_COLORS[rope_type][:3]) > 50 and _visible(img, AVATAR_COLOR[:3]) > 50:
                        break
                    if time.monotonic() > deadline:
                        raise SystemExit(f"the viewer did not draw the rope and the avatar in {RENDER_LIMIT_S:.0f} s")
                # The blueprint panel (left) is kept open for the demo's list of recordings; a
                # picture of one recording has more room for the world without it.
                # (the viewer is one canvas: its toggle is the top bar's first panel icon, at a
                # fixed distance from the right edge)
                page.mouse.click(width - 87, 18)
                time.sleep(SETTLE_S)
                page.screenshot(path=str(out))
            finally:
                browser.close()
    finally:
        stop(proc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "demo_straight.yaml"))
    ap.add_argument("--at", type=float, default=4.1, help="simulated seconds to show (the recording ends there)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "images" / "rerun_view.png"))
    ap.add_argument("--size", default="1600x900", help="browser viewport, WIDTHxHEIGHT pixels")
    args = ap.parse_args(argv)
    if not os.access(CHROMIUM, os.X_OK):
        print(f"{CHROMIUM} is missing: run bash tools/setup.sh --with-browser", file=sys.stderr)
        return 2
    width, height = (int(v) for v in args.size.lower().split("x"))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "shot.rrd"
        rope_type = record(args.scenario, args.at, rrd)
        screenshot(rrd, out, rope_type, width, height)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
