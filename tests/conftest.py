"""Shared test set-up: ROS isolation, markers, paths.

- Every process the tests start, and this one, keeps DDS on 127.0.0.1: the session's environment
  gets rope_sim's loopback DDS set-up (``rope_sim.adapters.ros_env.configure_dds``: the packaged
  Fast DDS profile, ``ROPE_SIM_DDS=loopback``) before anything imports rclpy, whatever the
  developer's shell sets.
- ``ros_domain_id`` gives each test its own ROS_DOMAIN_ID (1..101, valid for Fast DDS), so tests
  never see each other's nodes even when two pytest runs share the machine; ``ros_env`` is the
  matching environment dict for ``subprocess.Popen(..., env=ros_env)``.
- Markers: ``slow``, ``ros`` (starts ROS nodes), ``browser`` (drives Debian's chromium).
- ``artifacts_dir`` is the repository's git-ignored ``artifacts/`` folder for kept outputs.
"""
from __future__ import annotations

import itertools
import os
import re
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PKG_DIR = REPO_ROOT / "src" / "rope_sim"
CHROMIUM = Path("/usr/bin/chromium")

os.environ.pop("ROS_STATIC_PEERS", None)
# Playwright must only ever use Debian's chromium; it must never download a browser.
os.environ["PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD"] = "1"

try:  # normally installed editable by tools/setup.sh; this keeps a bare checkout usable
    import rope_sim  # noqa: F401
except ImportError:  # pragma: no cover - depends on the environment
    sys.path.insert(0, str(PKG_DIR))

from rope_sim.adapters.ros_env import configure_dds  # noqa: E402 - needs the path above

os.environ["ROPE_SIM_DDS"] = "loopback"
configure_dds(os.environ)

try:
    from hypothesis import settings as _hyp_settings

    # Timing-based deadlines fail randomly on a loaded 2-core machine; tests assert behaviour.
    _hyp_settings.register_profile("rope_sim", deadline=None, print_blob=True)
    _hyp_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "rope_sim"))
except ImportError:  # pragma: no cover
    pass

# --- ROS domain ids ------------------------------------------------------------------------
# Fast DDS computes ports from the domain id; 0..101 are valid on Linux. 0 is the default domain
# of anything else on the machine, so the tests use 1..101.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_DOMAIN_SPAN = DOMAIN_MAX - DOMAIN_MIN + 1


def _domain_sequence():
    """Domain ids for this process: distinct between pytest-xdist workers of one run (each
    takes every n-th id) and offset by the run's pid so two runs rarely start on the same id."""
    match = re.search(r"(\d+)$", os.environ.get("PYTEST_XDIST_WORKER", ""))
    if match:
        worker, workers = int(match.group(1)), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
        base = os.getppid()  # the controlling pytest process, shared by all workers
    else:
        worker, workers, base = 0, 1, os.getpid()
    for k in itertools.count():
        yield DOMAIN_MIN + (base + worker + k * max(workers, 1)) % _DOMAIN_SPAN


_domains = _domain_sequence()


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: takes more than a few seconds")
    config.addinivalue_line("markers", "ros: starts ROS 2 nodes (rclpy, DDS on localhost)")
    config.addinivalue_line("markers", "browser: drives Debian's /usr/bin/chromium headless")


@pytest.fixture(autouse=True)
def _no_sim_outlives_its_test():
    """A sim a test started and left running ends with the test. (Set up after the wider-scoped
    fixtures and torn down after the test's own: a module's shared sim, started before, stays.)"""
    import ros_probe

    since = len(ros_probe.STARTED)
    yield
    ros_probe.end_left_running(since)


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A ROS_DOMAIN_ID of this test's own, also set in os.environ for the test's duration."""
    domain = next(_domains)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROPE_SIM_DDS", "loopback")
    configure_dds(os.environ)  # a test that changed the DDS variables gets them back
    return domain


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict[str, str]:
    """Environment for ROS subprocesses of this test: its domain, DDS on loopback, unbuffered."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(ros_domain_id)
    env["ROPE_SIM_DDS"] = "loopback"
    configure_dds(env)
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    pythonpath = [str(PKG_DIR)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(pythonpath))
    return env


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """The repository's artifacts/ folder (git-ignored) for outputs worth keeping."""
    path = REPO_ROOT / "artifacts"
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    """Debian's chromium, for Playwright's ``executable_path``; installed by set-up."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(
            f"{CHROMIUM} is missing: run `bash tools/setup.sh --with-browser` (make test does)",
            pytrace=False,
        )
    return CHROMIUM
