"""Sweeps: many independent scenario runs on every core or on a Dask cluster.

Command line: ``python -m rope_sim.sweep SPEC.yaml --out DIR [--workers N] [--scheduler ADDRESS]
[--dry-run]`` (docs/sweeps.md). Python API:

- ``load_spec(path)`` -> Sweep (its ``runs``), ``execute(sweep, out_dir, ...)`` -> Report;
- ``run_tasks(fn, items, workers=..., scheduler=..., time_limit=...)`` yields ``(index, Outcome)``
  for any list of picklable items and a module-level ``fn`` (the benchmarks use it with their
  own axes); ``run_all`` returns the outcomes in the items' order.
"""
from __future__ import annotations

from .driver import Report, execute, overhead, write_table
from .runner import Outcome, TimeLimit, check_deadline, default_workers, run_all, run_tasks
from .spec import Run, SpecError, Sweep, load_spec

__all__ = ["Outcome", "Report", "Run", "SpecError", "Sweep", "TimeLimit", "check_deadline", "default_workers",
           "execute", "load_spec", "overhead", "run_all", "run_tasks", "write_table"]
