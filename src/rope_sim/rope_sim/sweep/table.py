"""results.csv: one row per run of a sweep, in the spec's order, from the runs' JSON files."""
from __future__ import annotations

import csv
import json
import math
import os

FIGURES = ("max_stretch", "peak_tension", "energy_start", "energy_change", "energy_max_growth", "events",
           "event_kinds", "fault", "final_x", "final_y", "final_vx", "final_vy", "final_on_ground", "final_rope")
# columns that describe the run's circumstances, not its physics
CIRCUMSTANCES = ("wall_s", "host", "lost", "commit", "code", "versions", "machine")


def columns(axes) -> list[str]:
    return (["run", "index", "repeat", *axes, "status", "error", *FIGURES, "steps", "sim_seconds"]
            + list(CIRCUMSTANCES))


def physics_columns(axes) -> list[str]:
    """The columns that must not change with the worker count, order or a resume."""
    return [c for c in columns(axes) if c not in CIRCUMSTANCES]


def row(record: dict, axes) -> dict:
    meta = record["sweep"]
    out = {"run": meta["id"], "index": meta["index"], "repeat": meta["repeat"],
           **{a: meta["values"].get(a, "") for a in axes}, "status": meta["status"], "error": meta["error"]}
    fig = record.get("figures") or {}
    for k in FIGURES:
        out[k] = fig.get(k, "")
    summ = record.get("summary") or {}
    out["steps"], out["sim_seconds"] = summ.get("steps", ""), summ.get("sim_seconds", "")
    for k in CIRCUMSTANCES:
        out[k] = meta.get(k, "")
    return out


def _cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return "" if v is None else str(v)


def write(path: str, rows: list[dict], axes) -> None:
    cols = columns(axes)
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k, "")) for k in cols})
    os.replace(tmp, path)


def read_record(path: str) -> dict | None:
    """A run's JSON, or None when missing or unreadable (a half-written file is never left:
    files are written through a temporary and renamed)."""
    try:
        with open(path) as f:
            rec = json.load(f)
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("sweep"), dict) else None
