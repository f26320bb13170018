"""Run a sweep: ``python -m rope_sim.sweep SPEC.yaml --out DIR [--workers N] [--scheduler ADDRESS] [--dry-run]``.

Every run of the spec's grid writes DIR/runs/<id>.json (the scenario runner's result) and a row
of DIR/results.csv. Re-running into the same DIR does only what is missing. A bad spec exits
with status 2 and a message naming the file and the field, before any run starts.
"""
from __future__ import annotations

import argparse
import json
import sys

from ..core.scenario import ScenarioError
from .driver import execute, overhead, status_of
from .runner import default_workers
from .spec import SpecError, load_spec


def _dry_run(sweep, out_dir) -> int:
    done = 0
    for run in sweep.runs:
        status = status_of(out_dir, run) if out_dir else None
        done += status is not None
        print(f"{run.id}  {json.dumps(run.values)}" + (f"  repeat {run.repeat}" if run.repeat else "")
              + (f"  [{status}]" if status else ""))
    print(f"{len(sweep.runs)} runs, {done} already in {out_dir}, {len(sweep.runs) - done} to run"
          if out_dir else f"{len(sweep.runs)} runs", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rope_sim.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("spec", help="sweep spec YAML (docs/sweeps.md)")
    ap.add_argument("--out", help="output folder (runs/, results.csv); required unless --dry-run")
    ap.add_argument("--workers", type=int, default=None,
                    help=f"local worker processes (default: all cores, here {default_workers()})")
    ap.add_argument("--scheduler", default=None, help="a Dask scheduler address, e.g. tcp://127.0.0.1:8786")
    ap.add_argument("--time-limit", type=float, default=None, help="wall seconds per run (overrides the spec's)")
    ap.add_argument("--retry-failed", action="store_true", help="run again the runs that failed (exception, "
                                                                 "time limit); by default a resume keeps them")
    ap.add_argument("--dry-run", action="store_true", help="list the runs (and which are done in --out); run nothing")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (there is none off a terminal anyway)")
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        ap.error("--workers must be >= 1")
    if args.time_limit is not None and not args.time_limit > 0:
        ap.error("--time-limit must be > 0")
    try:
        sweep = load_spec(args.spec)
    except (SpecError, ScenarioError) as e:
        print(f"sweep: error: {e}", file=sys.stderr)
        return 2
    if args.dry_run:
        return _dry_run(sweep, args.out)
    if not args.out:
        ap.error("--out DIR is required (or --dry-run)")
    try:
        rep = execute(sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                      retry_failed=args.retry_failed, progress=False if args.quiet else None,
                      time_limit=args.time_limit)
    except OSError as e:
        print(f"sweep: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sweep: interrupted; the finished runs are in {args.out}/runs and results.csv: run the same "
              f"command again to do the rest", file=sys.stderr)
        return 130
    where = f"Dask at {args.scheduler}" if args.scheduler else f"{rep.workers} local worker(s)"
    line = (f"sweep: {rep.planned} runs: {rep.ran} run now on {where}, {rep.skipped} kept from before; "
            f"{rep.failed} failed, {rep.faults} with faults; {rep.wall:.1f} s wall")
    if rep.ran:
        line += f", runner overhead {100 * overhead(rep):.1f} % over {rep.workers} worker(s)"
    print(line + f"; wrote {args.out}/results.csv", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
