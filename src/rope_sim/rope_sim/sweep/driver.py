"""A spec's sweep into a folder: DIR/runs/<id>.json (+ .rrd), DIR/results.csv; resumable.

Only this process writes into DIR (the workers return their results), each file through a
temporary and a rename: a worker or this process stopped at any moment leaves no half file,
and a run counts as done exactly when its JSON exists.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass

from . import ident, table
from .runner import Outcome, run_tasks
from .spec import Run, Sweep
from .task import run_scenario

REDO = ("worker lost",)  # statuses a resume always runs again
FAILED = ("exception", "time limit", "worker lost")


@dataclass
class Report:
    planned: int
    skipped: int  # finished before, kept
    ran: int
    failed: int  # of all planned runs: exception, time limit, worker lost
    faults: int  # runs that completed with a fault event (a blow-up, recorded as physics)
    wall: float  # this sweep's wall time
    run_wall: float  # the runs' own wall time, summed over the runs done now
    workers: int


def run_path(out_dir: str, run: Run, ext: str = "json") -> str:
    return os.path.join(out_dir, "runs", f"{run.id}.{ext}")


def status_of(out_dir: str, run: Run) -> str | None:
    rec = table.read_record(run_path(out_dir, run))
    return None if rec is None else rec["sweep"].get("status")


def pending(sweep: Sweep, out_dir: str, retry_failed: bool = False) -> list[Run]:
    redo = REDO + (FAILED if retry_failed else ())
    return [r for r in sweep.runs if (s := status_of(out_dir, r)) is None or s in redo]


def _status(out: Outcome) -> tuple[str, str]:
    if out.ok:
        return ("fault" if out.value["figures"]["fault"] else "ok"), ""
    kind = out.error.split(":", 1)[0]
    return (kind if kind in FAILED else "exception"), out.error


def _meta(sweep: Sweep, run: Run, out: Outcome) -> dict:
    status, error = _status(out)
    return {"id": run.id, "index": run.index, "values": run.values, "repeat": run.repeat, "status": status,
            "error": error, "wall_s": out.wall, "host": out.host, "lost": out.lost,
            "machine": out.value.get("machine", "") if out.ok else "", "commit": ident.commit(),
            "code": sweep.code, "versions": ident.versions_text(), "spec": sweep.path}


def _save(sweep: Sweep, out_dir: str, run: Run, out: Outcome) -> dict:
    """Write the run's JSON; return its table row."""
    meta = _meta(sweep, run, out)
    path = run_path(out_dir, run)
    if out.ok:
        # the worker's JSON object with "sweep" spliced in front: no decoding and re-encoding here
        body = out.value["json"]
        assert body.startswith("{") and len(body) > 2
        _write_text(path, '{"sweep": ' + json.dumps(meta) + ", " + body[1:])
        return table.row({"sweep": meta, "figures": out.value["figures"], "summary": out.value["summary"]},
                         sweep.axes)
    rec = {"sweep": meta, "params": run.data.get("params", {}), "samples": [], "events": [],
           **({"trace": out.trace} if out.trace else {})}
    _write_text(path, json.dumps(rec, allow_nan=True))
    return table.row(rec, sweep.axes)


def _write_text(path: str, text: str) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _write_bytes(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def execute(sweep: Sweep, out_dir: str, *, workers: int | None = None, scheduler: str | None = None,
            retry_failed: bool = False, progress: bool | None = None, time_limit: float | None = None) -> Report:
    """Run what is missing of ``sweep`` into ``out_dir`` and write results.csv."""
    os.makedirs(os.path.join(out_dir, "runs"), exist_ok=True)
    todo = pending(sweep, out_dir, retry_failed)
    limit = time_limit if time_limit is not None else sweep.time_limit
    if scheduler:
        from .dask_backend import cluster_threads

        parallel = cluster_threads(scheduler)
    else:
        from .runner import default_workers

        parallel = workers or default_workers()
    t0 = time.perf_counter()
    run_wall = 0.0
    ran = 0
    known: dict[str, dict] = {}  # rows of the runs done now (no need to read their files back)
    try:
        tasks = (sweep.task(r) for r in todo)
        for i, out in run_tasks(run_scenario, list(tasks), workers=workers, scheduler=scheduler,
                                time_limit=limit, progress=progress, desc="sweep"):
            run = todo[i]
            if out.ok and out.value.get("rrd") is not None:
                _write_bytes(run_path(out_dir, run, "rrd"), out.value["rrd"])
            known[run.id] = _save(sweep, out_dir, run, out)
            run_wall += out.wall
            ran += 1
    finally:
        rows = write_table(sweep, out_dir, known)
    wall = time.perf_counter() - t0
    return Report(planned=len(sweep.runs), skipped=len(sweep.runs) - len(todo), ran=ran,
                  failed=sum(r["status"] in FAILED for r in rows), faults=sum(r["status"] == "fault" for r in rows),
                  wall=wall, run_wall=run_wall, workers=parallel)


def write_table(sweep: Sweep, out_dir: str, known: dict | None = None) -> list[dict]:
    """results.csv from the finished runs of ``sweep`` (in the spec's order); returns the rows."""
    rows = []
    for run in sweep.runs:
        if known and run.id in known:
            rows.append(known[run.id])
            continue
        rec = table.read_record(run_path(out_dir, run))
        if rec is not None:
            rows.append(table.row(rec, sweep.axes))
    table.write(os.path.join(out_dir, "results.csv"), rows, sweep.axes)
    return rows


def overhead(report: Report) -> float:
    """(sweep wall × workers − Σ runs' own wall) / Σ runs' own wall."""
    if report.run_wall <= 0:
        return math.nan
    return (report.wall * report.workers - report.run_wall) / report.run_wall
