"""Assemble README.md from docs/readme/*.md and the parameter table (the single source of truth).

``python -m rope_sim.tools.build_readme`` rewrites README.md; ``--check`` exits 1 when it is stale
(a test runs the check, so the README's parameter table can never drift from core/params.py).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.params import markdown_table

ROOT = Path(__file__).resolve().parents[4]
PARTS = ["intro", "install", "playing", "ros", "teleop", "PARAMS", "ropes", "straight_rope", "levels",
         "objects", "scenario", "rerun", "bench", "reliability", "limits"]


def params_section() -> str:
    return ("## Parameters\n\nOne table in `src/rope_sim/rope_sim/core/params.py` declares the ROS parameters "
            "(with descriptors and ranges), validates scenarios and renders this table. Simulation "
            "parameters (node /world or /rope) are also scenario `params` keys.\n\n" + markdown_table() + "\n")


def build() -> str:
    chunks = []
    for name in PARTS:
        if name == "PARAMS":
            chunks.append(params_section())
            continue
        path = ROOT / "docs" / "readme" / f"{name}.md"
        if path.exists():
            chunks.append(path.read_text().strip() + "\n")
    return "\n".join(chunks)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if README.md is not up to date")
    args = ap.parse_args(argv)
    text = build()
    readme = ROOT / "README.md"
    if args.check:
        if not readme.exists() or readme.read_text() != text:
            print("README.md is stale: run python -m rope_sim.tools.build_readme", file=sys.stderr)
            return 1
        return 0
    readme.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
