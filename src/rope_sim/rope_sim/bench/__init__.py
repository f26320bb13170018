"""Benchmarks of the rope models: ``python -m rope_sim.bench {accuracy,stability,scaling,speed,all} [--quick]``.

Writes CSV, PNG plots and a Markdown summary into ``bench/results/`` at the repository root, or
``artifacts/bench-quick/`` for ``--quick`` (docs/readme/bench.md describes each benchmark and its
references).
"""
from __future__ import annotations


def main(argv=None) -> int:
    from .__main__ import main as _main

    return _main(argv)


__all__ = ["main"]
