"""Stability: a stress grid of pendulum swings, each cell marked stable / inaccurate / exploded.

Scene of every cell: a rope of 10 m from (20, 25) in scenes.open_box(), a 5 kg avatar released
from rest at 60 deg; rope.damping and the solver settings at their defaults (the parameter table's: 60 Hz x 4
substeps, at most 30 Newton passes) unless the cell varies them. Baselines run the same masses and geometry in
their own 60 Hz loop with one step per frame (pymunk: 10 iterations; Box2D: 8 velocity,
3 position iterations); the rate axis changes their step rate too.

Two sub-grids, sharing the default cell (mass ratio 100, EA 2e4 N, 60 Hz, 40 segments):
- A: mass ratio avatar/rope (1, 10, 100, 1000; rope.mass = 5 kg / ratio) x rope.stiffness
  (1e2, 2e4, 1e6, 1e8 N);
- B: physics.rate (30, 60, 120, 240 Hz) x segment count (5, 20, 40, 200; rope.segment_length =
  10 m / count).
Axes a model does not have (stiffness of a rigid chain, segments and mass of the straight rope)
are run once and marked n/a in the other cells.

Energy is computed the same way for every engine, from positions alone, at the end of every
frame (``FrameEnergy``: velocities by the central difference of the positions one substep before
and after, as ``energy.position_energy``), so no engine's position/velocity staggering counts as
growth. Our ropes run the World's rope and space loop without its per-frame glue
(``CoreSim(bare=True)``, as the accuracy part), which is the same motion for these scenes.

Marks:
- exploded: non-finite state, a rope/avatar fault event, a body leaving the level, a speed
  above 1000 m/s, or the energy growing by more than half the swing's energy;
- inaccurate (bounded): energy growth above 2 % of the swing energy, or a stretch beyond
  1 % + 2 x (peak tension / EA) (peak tension of the ideal swing, 2 M g + rope weight);
- stable: neither.
Long runs: the default cell for 1e5 frames (27.8 simulated minutes) for our spring rope (the
default model), 2e4 frames for every other engine (time budget), with the same marks.
"""
from __future__ import annotations

import math

import numpy as np

from .. import scenes
from . import baselines as B
from . import report as R
from .energy import position_energy

LENGTH, MASS, THETA, SECONDS, QUICK_SECONDS = 10.0, 5.0, 60.0, 5.0, 2.0
RATIOS = (1, 10, 100, 1000)
STIFF = (1e2, 2e4, 1e6, 1e8)
RATES = (30, 60, 120, 240)
SEGS = (5, 20, 40, 200)
DEFAULT = {"ratio": 100, "stiffness": 2e4, "rate": 60, "segments": 40}
LONG_FRAMES = 100_000  # the default cell of our spring rope (the default model)
LONG_FRAMES_OTHERS = 20_000  # the other engines' default cells
GROWTH_LIMIT = 0.02  # energy growth (of the swing's energy) beyond which a cell is inaccurate

ENGINES = ("spring", "rigid", "straight", "explicit", "pymunk-pin", "pymunk-spring", "box2d", "box2d-soft")
ELASTIC = {"spring", "straight", "explicit", "pymunk-spring", "box2d-soft"}
# which axes each engine has
HAS = {"spring": {"ratio", "stiffness", "rate", "segments"}, "explicit": {"ratio", "stiffness", "rate", "segments"},
       "pymunk-spring": {"ratio", "stiffness", "rate", "segments"},
       "box2d-soft": {"ratio", "stiffness", "rate", "segments"},
       "rigid": {"ratio", "rate", "segments"}, "pymunk-pin": {"ratio", "rate", "segments"},
       "box2d": {"ratio", "rate", "segments"}, "straight": {"stiffness", "rate"}}


def cells(quick: bool) -> list[dict]:
    if quick:
        return [dict(DEFAULT), {**DEFAULT, "ratio": 1000, "stiffness": 1e8}, {**DEFAULT, "rate": 30, "segments": 200}]
    out = []
    for r in RATIOS:
        for k in STIFF:
            out.append({**DEFAULT, "ratio": r, "stiffness": k})
    for rate in RATES:
        for n in SEGS:
            c = {**DEFAULT, "rate": rate, "segments": n}
            if c not in out:
                out.append(c)
    return out


def _canonical(engine: str, cell: dict) -> dict:
    """The cell with the axes the engine lacks set to the default (those runs are shared)."""
    return {k: (v if k in HAS[engine] else DEFAULT[k]) for k, v in cell.items()}


def build(engine: str, cell: dict):
    rope_mass = MASS / cell["ratio"]
    n = cell["segments"]
    th = math.radians(THETA)
    anchor = complex(*scenes.ANCHOR)
    end = anchor + LENGTH * complex(math.sin(th), -math.cos(th))
    bounds = (-1.0, -1.0, scenes.BOX_W + 1.0, scenes.BOX_H + 1.0)
    if engine in ("spring", "rigid", "straight", "explicit"):
        model = "spring" if engine == "explicit" else engine
        params = {"avatar.mass": MASS, "rope.mass": rope_mass, "rope.stiffness": cell["stiffness"],
                  "physics.rate": cell["rate"], "rope.segment_length": LENGTH / n}
        if engine == "explicit":
            params["rope.spring_method"] = "explicit"
        return B.CoreSim(scenes.pendulum(model, LENGTH, THETA, params), bare=True)  # (substep hook)
    from ..core.params import core_defaults

    damping = core_defaults()["rope.damping"]
    z0, rest = B.chain_geometry(anchor, end, n)
    settings = {"rate": cell["rate"], "substeps": 1, "iterations": 8 if engine.startswith("box2d") else 10}
    return B.make_chain(engine, z0, rest, rope_mass / n, MASS, settings, cell["stiffness"], damping,
                        bounds=bounds)


def energy_growth(cell: dict, e0: float, emax: float) -> float:
    """The largest energy gain as a fraction of the swing's energy."""
    rope_mass = MASS / cell["ratio"]
    return (emax - e0) / ((MASS + rope_mass / 2) * 9.81 * LENGTH * (1 - math.cos(math.radians(THETA))))


def classify(engine: str, cell: dict, sim, run, e0: float, emax: float, stretch: float) -> tuple[str, str]:
    rope_mass = MASS / cell["ratio"]
    growth = energy_growth(cell, e0, emax)
    if run.failed:
        return "exploded", f"{run.failed} at t={run.fail_t:.3g} s"
    if not math.isfinite(growth) or growth > 0.5:
        return "exploded", f"energy grew by {growth:.3g} x swing energy"
    allowed = 0.01
    if engine in ELASTIC:
        tpeak = 2 * MASS * 9.81 + rope_mass * 9.81
        allowed += 2 * tpeak / cell["stiffness"]
    if growth > GROWTH_LIMIT:
        return "inaccurate", f"energy grew by {growth:.3g} x swing energy"
    if stretch > allowed:
        return "inaccurate", f"stretch {stretch:.3g} > {allowed:.3g}"
    return "stable", ""


class FrameEnergy:
    """Position-only energy at the end of every ``every``-th frame; ``emax`` the largest, ``e0`` the release's.

    A sampled frame keeps its last two substeps' points (the frame's start counts as one), the
    next frame's first substep completes the sample; frames stepped through the hook are left out
    of the runner's timing. A sample across a change in the point count (a wrap) is skipped.
    """

    def __init__(self, sim, every: int = 1):
        self.sim, self.every = sim, max(1, int(every))
        z = sim.points()
        self.e0 = position_energy(z, z, z, 1.0, 1.0, *sim.energy_model())  # at rest: no kinetic energy
        self.emax = self.e0
        self._last: list = []
        self._held = None

    def substep_hook(self, f: int):
        sample = f % self.every == 0
        if not sample and self._held is None:
            return None
        last = self._last
        last.clear()

        def hook(k, h):
            pts = self.sim.points()
            if k == 1 and self._held is not None:
                self._finish(h, pts)
            if sample:
                last.append((h, pts))
                if len(last) > 2:
                    del last[0]

        hook.after = self._hold if sample else (lambda: None)
        return hook

    def _hold(self) -> None:
        (_, prev), (h1, cur) = self._last
        self._held = (prev, cur, h1)

    def _finish(self, h2: float, nxt) -> None:
        prev, cur, h1 = self._held
        self._held = None
        if len(prev) == len(cur) == len(nxt):
            e = position_energy(prev, cur, nxt, h1, h2, *self.sim.energy_model())
            self.emax = max(self.emax, e) if math.isfinite(e) else math.inf


def run_cell(engine: str, cell: dict, seconds: float, every: int = 1) -> dict:
    sim = build(engine, cell)
    energy = FrameEnergy(sim, every)
    state = {"stretch": 0.0}

    def probe(s, f):
        if f % every:
            return
        p = s.points()
        ln = float(np.sum(np.abs(np.diff(p))))
        state["stretch"] = max(state["stretch"], abs(ln / s.rest_length - 1.0))

    probe.substep_hook = energy.substep_hook
    check_every = 1 if isinstance(sim, B.CoreSim) else 5
    run = R.timed_run(sim, seconds, probe, check_every=check_every)
    mark, why = classify(engine, cell, sim, run, energy.e0, energy.emax, state["stretch"])
    cost = run.cost if run.wall > 0.0 else math.nan  # (every frame sampled: none timed)
    return {"engine": engine, **cell, "seconds": seconds, "frames": run.frames, "mark": mark, "why": why,
            "max_stretch": state["stretch"], "energy_growth": energy_growth(cell, energy.e0, energy.emax), "cost": cost}


def grid_jobs(quick: bool) -> list[tuple]:
    """The distinct (engine, cell) runs of the grid (cells an engine has no axis for are shared)."""
    jobs, seen = [], set()
    for eng in ENGINES:
        if quick and eng not in ("spring", "rigid", "straight"):
            continue
        for c in cells(quick):
            key = (eng, tuple(sorted(_canonical(eng, c).items())))
            if key not in seen:
                seen.add(key)
                jobs.append((eng, _canonical(eng, c)))
    return jobs


def _cell_job(job: tuple) -> dict:
    return run_cell(*job)


def grid_results(jobs: list[tuple], seconds: float, quiet: bool = False, workers: int = 1) -> dict:
    """run_cell of every (engine, cell) through the sweep runner: in this process for one
    worker, else on a local pool (the marks do not depend on it; the cells' costs then are
    timings under load, and only the serial long runs' costs are reported)."""
    from ..sweep import run_all

    outs = run_all(_cell_job, [(eng, c, seconds) for eng, c in jobs], workers=workers,
                   progress=not quiet, desc="stability grid",
                   longest_first=None if workers == 1 else (lambda job: job[1]["rate"] * job[1]["segments"]))
    results = {}
    for (eng, c), out in zip(jobs, outs):
        if not out.ok:
            raise RuntimeError(f"stability cell {eng} {c}: {out.error}\n{out.trace}")
        results[(eng, tuple(sorted(c.items())))] = {**out.value, "workers": workers}
    return results


def run(out_dir, quick: bool = False, quiet: bool = False, long_frames: int | None = None, workers: int = 1) -> dict:
    seconds = QUICK_SECONDS if quick else SECONDS
    grid = cells(quick)
    jobs = grid_jobs(quick)
    results = grid_results(jobs, seconds, quiet=quiet, workers=workers)
    rows = []
    for eng in ENGINES:
        for c in grid:
            key = (eng, tuple(sorted(_canonical(eng, c).items())))
            if key in results:
                r = dict(results[key])
                r.update(c)
                r["shared"] = _canonical(eng, c) != c
                rows.append(r)
    long_rows = []
    frames = 0 if quick else (LONG_FRAMES if long_frames is None else long_frames)
    if frames:
        for eng in R.progress(ENGINES, "stability long runs", quiet=quiet):
            n = frames if eng == "spring" else min(frames, LONG_FRAMES_OTHERS)
            r = run_cell(eng, dict(DEFAULT), n / DEFAULT["rate"], every=10)
            long_rows.append(r)
    R.write_csv(out_dir / "stability.csv", rows + [{**r, "long": True} for r in long_rows])
    if not quick:
        plot(out_dir, rows)
    return {"rows": rows, "long": long_rows, "markdown": markdown(rows, long_rows)}


COLORS = {"stable": "#4caf50", "inaccurate": "#ffc107", "exploded": "#e53935"}


def plot(out_dir, rows) -> None:
    plt = R.plt()
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["#4caf50", "#ffc107", "#e53935"])
    code = {"stable": 0, "inaccurate": 1, "exploded": 2}
    for name, (ax1, ax2, v1, v2) in {"A": ("ratio", "stiffness", RATIOS, STIFF),
                                     "B": ("rate", "segments", RATES, SEGS)}.items():
        fig, axes = plt.subplots(2, 4, figsize=(15, 7.2))
        for ax, eng in zip(axes.ravel(), ENGINES):
            m = np.full((len(v1), len(v2)), np.nan)
            for r in rows:
                if r["engine"] != eng:
                    continue
                other = {k: v for k, v in DEFAULT.items() if k not in (ax1, ax2)}
                if any(r[k] != v for k, v in other.items()):
                    continue
                if r[ax1] in v1 and r[ax2] in v2:
                    m[v1.index(r[ax1]), v2.index(r[ax2])] = code[r["mark"]]
            ax.imshow(m, cmap=cmap, vmin=0, vmax=2, origin="lower", aspect="auto")
            ax.set_xticks(range(len(v2)), [R.fmt(v) for v in v2])
            ax.set_yticks(range(len(v1)), [R.fmt(v) for v in v1])
            ax.set_xlabel(ax2)
            ax.set_ylabel(ax1)
            ax.set_title(eng + ("" if {ax1, ax2} <= HAS[eng] else " (axis n/a: repeated)"), fontsize=9)
        fig.suptitle(f"stability grid {name}: green stable, amber bounded but inaccurate, red exploded", fontsize=10)
        fig.tight_layout()
        fig.savefig(out_dir / f"stability_{name}.png", dpi=100)
        plt.close(fig)


def markdown(rows, long_rows) -> str:
    lines = ["### Stability: counts per engine", ""]
    summ = []
    for eng in dict.fromkeys(r["engine"] for r in rows):
        sel = [r for r in rows if r["engine"] == eng and not r.get("shared")]
        summ.append({"engine": eng, "cells": len(sel), **{m: sum(r["mark"] == m for r in sel)
                                                          for m in ("stable", "inaccurate", "exploded")}})
    lines.append(R.md_table(summ, ["engine", "cells", "stable", "inaccurate", "exploded"]))
    lines += ["", "Cells that are not stable (distinct runs only):", ""]
    bad = [r for r in rows if r["mark"] != "stable" and not r.get("shared")]
    lines.append(R.md_table(bad, ["engine", "ratio", "stiffness", "rate", "segments", "mark", "why"])
                 if bad else "none")
    if long_rows:
        lines += ["", "Long runs of the default cell (frames run; an exploded run stops at its failure):", ""]
        lines.append(R.md_table(long_rows, ["engine", "frames", "mark", "why", "max_stretch", "cost"],
                                ["engine", "frames run", "mark", "why", "max stretch", "cost (s/s)"]))
    return "\n".join(lines)
