"""Shared benchmark plumbing: timed runs, Pareto fronts, CSV, plots, Markdown, machine info."""
from __future__ import annotations

import csv
import datetime as _dt
import math
import os
import platform
import time
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np


def results_dir(path: str | os.PathLike | None = None, quick: bool = False) -> Path:
    """bench/results/ at the repository root (or ``path``), created when missing.

    A quick run defaults to the git-ignored artifacts/bench-quick/ instead: its few cells must not
    replace the committed results of a full run.
    """
    if path is None:
        here = Path(__file__).resolve()
        # <repo>/src/rope_sim/rope_sim/bench/report.py -> <repo>
        root = here.parents[4] if len(here.parents) > 4 and (here.parents[4] / "src").is_dir() else Path.cwd()
        path = root / "artifacts" / "bench-quick" if quick else root / "bench" / "results"
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


# --------------------------------------------------------------------------------------------
# machine
def machine_info() -> dict:
    import numpy
    import pymunk
    import scipy

    from ..sweep.ident import cpu_model

    cpu = cpu_model("unknown")
    try:
        import Box2D
        box2d = getattr(Box2D, "__version__", "?")
    except ImportError:
        box2d = "missing"
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "pymunk": pymunk.version,
            "box2d": box2d, "platform": platform.platform(), "loadavg": " ".join(f"{x:.2f}" for x in load)}


def machine_line(info: dict) -> str:
    return (f"{info['date']}; {info['nproc']} cores ({info['cpu']}); Python {info['python']}, "
            f"numpy {info['numpy']}, scipy {info['scipy']}, pymunk {info['pymunk']}, Box2D {info['box2d']}; "
            f"load average at start {info['loadavg']}")


# --------------------------------------------------------------------------------------------
# timed runs
class Run:
    """Result of ``timed_run``: the wall cost and whether the sim failed."""

    def __init__(self, frames: int, cost: float, wall: float, failed: str | None, fail_t: float | None):
        self.frames, self.cost, self.wall, self.failed, self.fail_t = frames, cost, wall, failed, fail_t


def timed_run(sim, seconds: float, probe: Callable | None = None, chunk_frames: int | None = None,
              check_every: int = 1, stop_on_fail: bool = True) -> Run:
    """Step ``sim`` for ``seconds`` of simulated time; only ``sim.step()`` is timed.

    The cost (wall seconds per simulated second) is the minimum over chunks of
    ``chunk_frames`` frames (default: one simulated second, at least 10 frames): the machine is
    shared, noise only ever adds time, so the fastest chunk is the best estimate of the work.
    ``probe(sim, frame)`` is called after every frame, untimed. A probe with a
    ``substep_hook(frame)`` method may ask for a frame to be stepped with a per-substep hook
    (``sim.step(hook)``, then ``hook.after()``); such frames are left out of the timing.
    """
    dt = sim.dt
    frames = int(round(seconds / dt))
    chunk = chunk_frames or max(10, int(round(1.0 / dt)))
    chunk = max(1, min(chunk, frames))
    best = math.inf
    total = 0.0
    acc, n_acc, timed = 0.0, 0, 0
    failed, fail_t = None, None
    pc = time.perf_counter
    wants = getattr(probe, "substep_hook", None)
    for f in range(frames):
        hook = wants(f) if wants is not None else None
        if hook is not None:  # a frame the probe samples substep by substep: not timed
            sim.step(hook)
            hook.after()
        else:
            t0 = pc()
            sim.step()
            el = pc() - t0
            total += el
            acc += el
            n_acc += 1
            timed += 1
            if n_acc == chunk:
                best = min(best, acc / n_acc)
                acc, n_acc = 0.0, 0
        if (f + 1) % check_every == 0 or f == frames - 1:
            failed = sim.check()
            if failed:
                fail_t = (f + 1) * dt
                if stop_on_fail:
                    break
        if probe is not None:
            probe(sim, f)
    if not math.isfinite(best):
        best = (total / max(1, timed))
    return Run(f + 1, best / dt, total, failed, fail_t)


# --------------------------------------------------------------------------------------------
# Pareto fronts and comparisons
def pareto(costs: Sequence[float], errors: Sequence[float]) -> list[int]:
    """Indices of the non-dominated points (lower cost and lower error), sorted by cost."""
    pts = [(c, e, i) for i, (c, e) in enumerate(zip(costs, errors))
           if math.isfinite(c) and math.isfinite(e) and e > 0]
    pts.sort()
    front, best = [], math.inf
    for c, e, i in pts:
        if e < best:
            front.append(i)
            best = e
    return front


def _front_xy(costs, errors):
    idx = pareto(costs, errors)
    return np.array([costs[i] for i in idx]), np.array([errors[i] for i in idx])


def _interp_loglog(x, xs, ys):
    return float(np.exp(np.interp(np.log(x), np.log(xs), np.log(ys))))


def budget_ratios(ours: tuple, base: tuple) -> dict:
    """Our error / the baseline's best error within the same budget, at each point of our front.

    For each of our Pareto-front runs (cost c, error e): the baseline's best error over all its
    runs that cost at most c -- a run that blew up counts as an unbounded error, and a baseline
    whose every run was cheaper than c is credited with its best one (generous to it: it is
    not asked to turn the extra budget into accuracy). Undefined where the baseline has no run
    that cheap. Unlike ``compare_fronts`` this needs no overlap of the stable cost ranges, so a
    baseline that explodes at our cost is compared too (ratio 0). Returns the geometric mean,
    min and max of the defined ratios, their count, and how many were against exploded runs.
    """
    oc, oe = _front_xy(*ours)
    bc = np.asarray(base[0], dtype=float)
    be = np.asarray(base[1], dtype=float)
    be = np.where(np.isfinite(be), be, np.inf)
    ratios, exploded = [], 0
    for c, e in zip(oc, oe):
        within = bc <= c
        if not within.any():
            continue
        best = float(be[within].min())
        if best == math.inf:
            ratios.append(0.0)
            exploded += 1
        elif best > 0:
            ratios.append(e / best)
    out = {"budget_ratio": math.nan, "budget_ratio_min": math.nan, "budget_ratio_max": math.nan,
           "budget_points": len(ratios), "budget_exploded": exploded}
    if ratios:
        r = np.array(ratios)
        pos = r[r > 0]  # (the geometric mean of the finite comparisons; 0 if all exploded)
        out.update(budget_ratio=float(np.exp(np.mean(np.log(pos)))) if len(pos) else 0.0,
                   budget_ratio_min=float(r.min()), budget_ratio_max=float(r.max()))
    return out


def compare_fronts(ours: tuple, base: tuple, samples: int = 25) -> dict:
    """Our error / theirs at equal cost, our cost / theirs at equal error, on the overlaps.

    ``ours`` and ``base`` are (costs, errors). Fronts are interpolated log-log between their
    points (the best error reachable at a cost between two measured settings is assumed to lie
    on the straight log-log line between them). Returns geometric means and ranges of the ratios
    over the overlapping range, or a note when the fronts do not overlap.
    """
    oc, oe = _front_xy(*ours)
    bc, be = _front_xy(*base)
    out = {"err_ratio": math.nan, "err_ratio_min": math.nan, "err_ratio_max": math.nan,
           "cost_ratio": math.nan, "cost_ratio_min": math.nan, "cost_ratio_max": math.nan, "note": ""}
    if len(oc) == 0 or len(bc) == 0:
        out["note"] = "no stable point for " + ("ours" if len(oc) == 0 else "the baseline")
        return out
    notes = []
    lo, hi = max(oc.min(), bc.min()), min(oc.max(), bc.max())
    if lo <= hi:
        xs = np.geomspace(lo, hi, samples) if hi > lo else np.array([lo])
        r = np.array([_interp_loglog(x, oc, oe) / _interp_loglog(x, bc, be) for x in xs])
        out.update(err_ratio=float(np.exp(np.mean(np.log(r)))), err_ratio_min=float(r.min()),
                   err_ratio_max=float(r.max()))
    else:
        notes.append("cost ranges do not overlap")
    # equal error: both fronts are decreasing in error with cost; interpolate cost(error)
    elo, ehi = max(oe.min(), be.min()), min(oe.max(), be.max())
    if elo <= ehi:
        es = np.geomspace(elo, ehi, samples) if ehi > elo else np.array([elo])
        r = np.array([_interp_loglog(e, oe[::-1], oc[::-1]) / _interp_loglog(e, be[::-1], bc[::-1]) for e in es])
        out.update(cost_ratio=float(np.exp(np.mean(np.log(r)))), cost_ratio_min=float(r.min()),
                   cost_ratio_max=float(r.max()))
    else:
        if oe.min() < be.min():
            notes.append(f"error ranges do not overlap: ours reaches {oe.min():.2g}, the baseline at best "
                         f"{be.min():.2g}")
        else:
            notes.append(f"error ranges do not overlap: the baseline reaches {be.min():.2g}, ours at best "
                         f"{oe.min():.2g}")
    if lo > hi:
        # a ratio at the nearest costs is still informative: say which one is cheaper at its best
        notes.append(f"our costs {oc.min():.3g}..{oc.max():.3g}, baseline {bc.min():.3g}..{bc.max():.3g} s/s")
    out["note"] = "; ".join(notes)
    return out


# --------------------------------------------------------------------------------------------
# files
def write_csv(path: Path, rows: list[dict], columns: Sequence[str] | None = None) -> None:
    cols = list(columns or [])
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k, "")) for k in cols})


def _csv_value(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def fmt(v, digits: int = 3) -> str:
    if v is None or v == "":
        return "—"
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    if v != 0 and (abs(v) >= 1e4 or abs(v) < 1e-2):
        return f"{v:.{max(1, digits - 1)}e}"
    return f"{v:.{digits}g}"


def md_table(rows: list[dict], columns: Sequence[str], headers: Sequence[str] | None = None) -> str:
    headers = list(headers or columns)
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |")
    return "\n".join(out)


def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot


def progress(iterable: Iterable, desc: str, total: int | None = None, quiet: bool = False):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return iterable
    return tqdm(iterable, desc=desc, total=total, disable=quiet, leave=False, dynamic_ncols=True)
