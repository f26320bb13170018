"""Run ids and provenance: what a run's result depends on, hashed; where and with what it ran."""
from __future__ import annotations

import functools
import hashlib
import json
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # rope_sim/
# the packages whose versions can change a run's numbers
PHYSICS_PACKAGES = ("numpy", "pymunk", "numba", "llvmlite", "scipy")


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


@functools.lru_cache(maxsize=None)
def code_version(record: bool = False) -> str:
    """A hash of the source a scenario run executes: the core, the sweep's run task and, for
    recorded runs, the Rerun adapter; plus the versions of the numerical packages."""
    files = sorted((PACKAGE_DIR / "core").rglob("*.py")) + [PACKAGE_DIR / "sweep" / "task.py"]
    if record:
        files.append(PACKAGE_DIR / "adapters" / "rerun_log.py")
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(PACKAGE_DIR)).encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    h.update(json.dumps(package_versions(), sort_keys=True).encode())
    return h.hexdigest()[:16]


def run_id(parts: dict) -> str:
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def package_versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PHYSICS_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = ""
    return out


def versions_text() -> str:
    return " ".join(f"{k}={v}" for k, v in package_versions().items() if v)


@functools.lru_cache(maxsize=None)
def commit() -> str:
    """The checkout's commit (+dirty when the package's source has uncommitted changes), or ''."""
    repo = PACKAGE_DIR.parents[1]
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return ""
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--", str(PACKAGE_DIR)],
                               capture_output=True, text=True, timeout=10)
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return ""


def cpu_model(default: str | None = None) -> str:
    """The processor's model name from /proc/cpuinfo (``default``, or platform's name, elsewhere)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return default if default is not None else (platform.processor() or platform.machine())


@functools.lru_cache(maxsize=None)
def machine() -> str:
    return f"{socket.gethostname()} ({cpu_model()}, {platform.system()} {platform.release()})"
