"""Sweep benchmark: the runner's overhead on a 1000-run grid, and the benchmarks' grids on 1 and N workers.

- ``sweeps/bench_1000.yaml`` (1000 runs of 4 s of the hanging spring rope) on the local pool and on
  a Dask cluster started here on 127.0.0.1 (``sweep.cluster.LoopbackCluster``), each with N workers
  of one thread. Overhead = (sweep wall × N − Σ runs' own wall) / Σ runs' own wall: what the runner
  adds to the runs (the pool's start-up, transport, writing the files, idle workers at the end).
  The Dask cluster is started (its workers preloaded) before the sweep, as a user's cluster is
  there before a sweep; its start-up time is reported beside the overhead, not in it.
- The stability grid (without the long runs) and the error side of the accuracy sweep on one
  worker (in this process, as before) and on N, side by side: wall times, and whether the marks
  and errors are identical.
``--quick``: 27 runs (the first three values of each axis), the quick stability and accuracy grids.
"""
from __future__ import annotations

import math
import os
import tempfile
import time

from . import report as R

GOAL_OVERHEAD = 0.05  # of the runs' own wall time
GOAL_PARALLEL = 0.6  # wall on 2 workers / serial wall
SPEC = "bench_1000.yaml"


def _spec_path(quick: bool, tmp: str) -> str:
    from ..paths import repo_or_share_dir
    from ..sweep.spec import read_yaml

    path = str(repo_or_share_dir("scenarios").parent / "sweeps" / SPEC)
    if not quick:
        return path
    import yaml

    data = read_yaml(path)
    data["grid"] = {k: v[:3] for k, v in data["grid"].items()}
    small = os.path.join(tmp, "bench_quick.yaml")
    with open(small, "w") as f:
        yaml.safe_dump(data, f)
    return small


def overhead_rows(quick: bool, workers: int, quiet: bool) -> list[dict]:
    from ..sweep import execute, load_spec, overhead
    from ..sweep.cluster import LoopbackCluster

    rows = []
    with tempfile.TemporaryDirectory(prefix="rope_sim_bench_sweep_") as tmp:
        sweep = load_spec(_spec_path(quick, tmp))
        rep = execute(sweep, os.path.join(tmp, "local"), workers=workers, progress=not quiet)
        rows.append({"backend": "local pool", "workers": rep.workers, "runs": rep.ran, "failed": rep.failed,
                     "wall": rep.wall, "run_wall": rep.run_wall, "overhead": overhead(rep), "cluster_start": math.nan})
        # (the cluster is up before the sweep, as a user's would be: its start is reported apart)
        t0 = time.perf_counter()
        with LoopbackCluster(workers) as cluster:
            started = time.perf_counter() - t0
            rep = execute(sweep, os.path.join(tmp, "dask"), scheduler=cluster.address, progress=not quiet)
        rows.append({"backend": "dask (loopback)", "workers": rep.workers, "runs": rep.ran, "failed": rep.failed,
                     "wall": rep.wall, "run_wall": rep.run_wall, "overhead": overhead(rep), "cluster_start": started})
    return rows


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def same_values(a: list[list], b: list[list]) -> bool:
    """Whether two tables hold the same values, a NaN equal to a NaN (``==`` says a failed run's
    NaN differs from the same NaN after it came back from a worker)."""
    def key(v):
        return ("nan",) if isinstance(v, float) and math.isnan(v) else v

    return [[key(v) for v in row] for row in a] == [[key(v) for v in row] for row in b]


def parallel_rows(quick: bool, workers: int, quiet: bool) -> list[dict]:
    from . import accuracy as A
    from . import stability as S

    rows = []
    jobs = S.grid_jobs(quick)
    seconds = S.QUICK_SECONDS if quick else S.SECONDS
    keys = ("mark", "why", "max_stretch", "frames")
    serial, w1 = _timed(lambda: S.grid_results(jobs, seconds, quiet=quiet, workers=1))
    pooled, wn = _timed(lambda: S.grid_results(jobs, seconds, quiet=quiet, workers=workers))
    same = same_values([[r[k] for k in keys] for r in serial.values()], [[r[k] for k in keys] for r in pooled.values()])
    rows.append({"part": "stability grid", "runs": len(jobs), "workers": workers, "serial_wall": w1,
                 "parallel_wall": wn, "ratio": wn / w1, "identical": same})
    ajobs = A.plan(quick)
    keys = ("error", "value", "reference", "failed")
    serial, w1 = _timed(lambda: A.error_rows(ajobs, quick, quiet=quiet, workers=1))
    pooled, wn = _timed(lambda: A.error_rows(ajobs, quick, quiet=quiet, workers=workers))
    same = same_values([[r.get(k) for k in keys] for r in serial], [[r.get(k) for k in keys] for r in pooled])
    rows.append({"part": "accuracy errors", "runs": len(ajobs), "workers": workers, "serial_wall": w1,
                 "parallel_wall": wn, "ratio": wn / w1, "identical": same})
    return rows


def run(out_dir, quick: bool = False, quiet: bool = False, workers: int | None = None) -> dict:
    from ..sweep import default_workers

    n = workers if workers and workers > 1 else max(2, default_workers())
    over = overhead_rows(quick, n, quiet)
    par = parallel_rows(quick, n, quiet)
    R.write_csv(out_dir / "sweep_overhead.csv", over)
    R.write_csv(out_dir / "sweep_parallel.csv", par)
    return {"overhead": over, "parallel": par, "checks": checks(over, par, quick), "markdown": markdown(over, par)}


def checks(over, par, quick: bool) -> list[dict]:
    out = []
    for r in over:
        v = r["overhead"]
        out.append({"check": f"sweep runner overhead, {r['runs']} runs, {r['backend']}, {r['workers']} workers",
                    "value": v, "limit": GOAL_OVERHEAD, "met": None if quick else bool(v <= GOAL_OVERHEAD),
                    "note": f"{r['failed']} failed runs" if r["failed"] else ""})
        if r["failed"]:
            out[-1]["met"] = False
    for r in par:
        out.append({"check": f"{r['part']}: same results on {r['workers']} workers as serial",
                    "value": r["identical"], "limit": True, "met": r["identical"]})
        out.append({"check": f"{r['part']}: wall on {r['workers']} workers / serial", "value": r["ratio"],
                    "limit": GOAL_PARALLEL, "met": None if quick else bool(r["ratio"] <= GOAL_PARALLEL),
                    "note": f"{r['parallel_wall']:.3g} s against {r['serial_wall']:.3g} s", "timing": True})
    return out


def markdown(over, par) -> str:
    lines = ["### Sweeps: the runner's overhead", "",
             "overhead = (sweep wall × workers − Σ runs' own wall) / Σ runs' own wall", ""]
    lines.append(R.md_table(over, ["backend", "workers", "runs", "failed", "wall", "run_wall", "overhead",
                                   "cluster_start"],
                            ["backend", "workers", "runs", "failed", "sweep wall (s)", "Σ runs' wall (s)",
                             "overhead", "cluster start before the sweep (s)"]))
    lines += ["", "### Sweeps: benchmark grids on one worker and on several, side by side", ""]
    lines.append(R.md_table(par, ["part", "runs", "workers", "serial_wall", "parallel_wall", "ratio", "identical"],
                            ["part", "runs", "workers", "serial wall (s)", "parallel wall (s)", "ratio",
                             "identical marks / errors"]))
    return "\n".join(lines)
