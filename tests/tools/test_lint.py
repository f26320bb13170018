"""The pinned linter (ruff, requirements.txt; rules in ruff.toml) finds nothing in src/ and tests/.

A stale ``# noqa`` is itself a finding (RUF100), so the codes written in the source stay true.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


PIN = re.search(r"^ruff==(\S+)$", (REPO / "requirements.txt").read_text(), re.M).group(1)


def _ruff() -> Path:
    """The venv's own ruff (requirements.txt); a sourced ROS install may have it on PATH instead."""
    ruff = Path(sys.executable).parent / "ruff"
    if not ruff.is_file():
        ruff = Path(shutil.which("ruff") or ruff)
    assert ruff.is_file(), f"{ruff} is missing: run `bash tools/setup.sh` (or pip install ruff=={PIN})"
    return ruff


def test_ruff_is_the_pinned_version():
    out = subprocess.run([str(_ruff()), "--version"], capture_output=True, text=True).stdout
    assert out.split() == ["ruff", PIN], out


def test_ruff_finds_nothing_in_src_and_tests():
    proc = subprocess.run([str(_ruff()), "check", "--no-cache", "src", "tests"], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 0, f"ruff check src tests:\n{proc.stdout}{proc.stderr}"
