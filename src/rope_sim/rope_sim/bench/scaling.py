"""Scaling: cost per step against segment count, level size and rope count; the skip switches.

Every timing here is a ratio of runs made side by side in this process: the variants of one
comparison are stepped in alternating chunks (A, B, A, B, ...) and each keeps the minimum
chunk time over ``K`` chunks (the machine is shared, so noise only ever adds time).

- segments: a spring and a rigid rope of 10 m released at 60° with 5..200 segments
  (rope.segment_length = 10 m / n), and the PinJoint chain of the same geometry;
- level size: square levels from scenes.lattice_level (walls, a ceiling slab and a lattice of pegs
  everywhere but near the rope) of 24² .. 384² tiles; a spring rope and a straight rope swing
  in the same place in each;
- ropes: N worlds stepped one after the other (what N independent simulations cost), and N
  ropes with their avatars in one pymunk space built from the core classes (what a World with
  several ropes would cost);
- skips, each measured on and off: merged tiles vs one shape per tile (WorldOptions.merge_tiles,
  default level, the avatar walking), a resting avatar asleep vs kept awake (allow_sleep), a
  world without a rope vs with one (and vs the bare pymunk step of the same space), wrap checks
  from the corner grid vs a scan of all corners (corner_query), and Rerun logging: off, on with
  the static geometry once (the adapter's behaviour), on with the geometry re-logged every frame.
"""
from __future__ import annotations

import math
import os
import tempfile
import time

import numpy as np

from .. import scenes
from ..core.level import load_level
from ..core.world import World, WorldOptions
from . import baselines as B
from . import report as R

K = 7  # chunks per variant (min of K)


def _chunk_time(step, frames: int) -> float:
    t0 = time.perf_counter()
    for _ in range(frames):
        step()
    return (time.perf_counter() - t0) / frames


def side_by_side(steppers: dict, frames: int = 30, k: int = K, warm: int = 5) -> dict:
    """Seconds per frame of each stepper (min over k alternating chunks)."""
    for s in steppers.values():
        for _ in range(warm):
            s()
    best = {name: math.inf for name in steppers}
    for _ in range(k):
        for name, s in steppers.items():
            best[name] = min(best[name], _chunk_time(s, frames))
    return best


# --------------------------------------------------------------------------------------------
def segments(quick: bool) -> list[dict]:
    counts = (5, 20, 50) if quick else (5, 10, 20, 40, 100, 200)
    rows = []
    th = math.radians(60)
    anchor = complex(*scenes.ANCHOR)
    end = anchor + 10.0 * complex(math.sin(th), -math.cos(th))
    for n in R.progress(counts, "scaling: segments", quiet=True):
        steppers = {}
        for kind in ("spring", "rigid"):
            w = scenes.pendulum(kind, 10.0, 60.0, {"rope.segment_length": 10.0 / n})
            steppers[kind] = w.step
        z0, rest = B.chain_geometry(anchor, end, n)
        pin = B.make_chain("pymunk-pin", z0, rest, 0.05 / n, 5.0, {"rate": 60, "substeps": 4, "iterations": 10},
                           2e4, 0.0)
        steppers["pymunk-pin (4 substeps)"] = pin.step
        t = side_by_side(steppers, frames=10 if quick else 20, k=3 if quick else K)
        for name, v in t.items():
            rows.append({"measure": "segments", "variant": name, "x": n, "us_per_step": v * 1e6,
                         "rtf": 1.0 / (60 * v)})
    return rows


def level_size(quick: bool) -> list[dict]:
    """Every size's worlds in one side-by-side run: the goal compares sizes, so a slow spell of
    the machine must not fall on one size's chunks only."""
    sizes = (24, 96) if quick else (24, 48, 96, 192, 384)
    steppers, levels = {}, {}
    for n in R.progress(sizes, "scaling: level size", quiet=True):
        level = levels[n] = scenes.lattice_level(n)
        anchor = (6.0, (n - 4) * 0.5)
        for kind, opt in (("spring", WorldOptions()), ("straight", WorldOptions()),
                          ("straight", WorldOptions(corner_query="scan")), ("spring", WorldOptions(merge_tiles=False))):
            th = math.radians(50)
            start = (anchor[0] + 5.0 * math.sin(th), anchor[1] - 5.0 * math.cos(th))
            w = World(level, {"rope.type": kind}, start, options=opt)
            assert w.attach(anchor).ok
            name = kind + ("" if opt == WorldOptions() else
                           (" scan" if opt.corner_query == "scan" else " per-tile shapes"))
            steppers[(n, name)] = w.step
    t = side_by_side(steppers, frames=10 if quick else 20, k=3 if quick else K)
    return [{"measure": "level size", "variant": name, "x": levels[n].tile_count, "grid": f"{n}x{n}",
             "us_per_step": v * 1e6, "rtf": 1.0 / (60 * v)} for (n, name), v in t.items()]


class SharedSpace:
    """N spring ropes with their avatars in one pymunk space, stepped like World.step does."""

    def __init__(self, n: int):
        from ..core.avatar import Avatar
        from ..core.params import core_defaults
        from ..core.ropes import SpringRope
        from ..core.ropes.base import Anchor, RopeContext

        self.params = core_defaults()
        self.world = World(scenes.open_box(), {}, (20.0, 20.0))  # the level and its space
        space = self.world.space
        self.ropes, self.avatars = [], []
        for i in range(n):
            ax = 8.0 + 24.0 * i / max(1, n - 1) if n > 1 else 20.0
            th = math.radians(60)
            start = (ax + 6 * math.sin(th), 25.0 - 6 * math.cos(th))
            av = Avatar(space, start, 0.6, 5.0)
            ctx = RopeContext(space=space, avatar=av.body, params=lambda: self.params)
            self.ropes.append(SpringRope(ctx, Anchor.at(space.static_body, (ax, 25.0)), 6.0, self.params))
            self.avatars.append(av)
        self.world.space.sleep_time_threshold = float("inf")
        self.world.avatar.body.position = (20.0, 2.0)

    def step(self) -> None:
        h = 1.0 / 60 / 4
        space = self.world.space
        for _ in range(4):
            for r in self.ropes:
                r.pre_substep(h)
            space.step(h)
            for r in self.ropes:
                r.post_substep(h)


def ropes(quick: bool) -> list[dict]:
    counts = (1, 4) if quick else (1, 2, 4, 8)
    rows = []
    for n in R.progress(counts, "scaling: ropes", quiet=True):
        worlds = [scenes.pendulum("spring", 6.0, 60.0) for _ in range(n)]

        def step_all(ws=worlds):
            for w in ws:
                w.step()

        shared = SharedSpace(n)
        t = side_by_side({"N worlds": step_all, "N ropes in one space": shared.step},
                         frames=10 if quick else 20, k=3 if quick else K)
        for name, v in t.items():
            rows.append({"measure": "ropes", "variant": name, "x": n, "us_per_step": v * 1e6,
                         "us_per_rope": v * 1e6 / n})
    return rows


# --------------------------------------------------------------------------------------------
def default_level():
    from ..paths import find_level

    return load_level(find_level("default.tmx"))


def default_scene(points: int = 50, options: WorldOptions | None = None, rope: bool = True) -> World:
    """levels/default.tmx, default parameters, a spring rope fired straight up from the spawn with
    ``points`` points (rope.segment_length = length / (points − 1)); the avatar swinging."""
    level = default_level()
    w = World(level, {}, options=options)
    if rope:
        w.set_input(0, 1)
        res = w.fire()
        assert res.ok, res.message()
        length = res.length
        w.release()
        w.set_params({"rope.segment_length": length / (points - 1)})
        w.set_input(0, 1)
        res = w.fire()
        assert res.ok, res.message()
        assert len(w.rope.points()) == points, len(w.rope.points())
        w.set_input(1, 0)
    w.pop_events()
    return w


def _swinger(w: World):
    state = {"f": 0}

    def step():
        f = state["f"]
        if w.rope is not None and f % 60 == 0:
            w.set_input(1 if (f // 60) % 2 == 0 else -1, 0)
        w.step()
        state["f"] = f + 1
    return step


def _walker(w: World):
    state = {"f": 0}

    def step():
        f = state["f"]
        if f % 90 == 0:
            w.set_input(1 if (f // 90) % 2 == 0 else -1, 0)
        w.step()
        state["f"] = f + 1
    return step


def skips(quick: bool, tmp: str) -> tuple[list[dict], list[str]]:
    rows, notes = [], []
    frames, k = (10, 3) if quick else (30, K)

    def add(measure, t, base_name):
        for name, v in t.items():
            rows.append({"measure": measure, "variant": name, "us_per_step": v * 1e6, "rtf": 1 / (60 * v),
                         "ratio": v / t[base_name]})

    # merged vs per-tile
    a, b = World(default_level()), World(default_level(), options=WorldOptions(merge_tiles=False))
    add("merge_tiles (walking, no rope)", side_by_side({"merged": _walker(a), "per tile": _walker(b)}, frames, k),
        "merged")
    a, b = default_scene(), default_scene(options=WorldOptions(merge_tiles=False))
    add("merge_tiles (50-point spring rope)", side_by_side({"merged": _swinger(a), "per tile": _swinger(b)}, frames, k),
        "merged")
    # sleep: a resting avatar
    a, b = World(default_level()), World(default_level(), options=WorldOptions(allow_sleep=False))
    for w in (a, b):
        w.step(120)  # land and fall asleep
    add("allow_sleep (resting avatar)", side_by_side({"asleep allowed": a.step, "kept awake": b.step}, frames, k),
        "asleep allowed")
    notes.append(f"resting avatar asleep after 2 s: {a.avatar.body.is_sleeping} (allowed), "
                 f"{b.avatar.body.is_sleeping} (kept awake)")
    # rope vs none vs the bare space
    a, b = World(default_level()), default_scene()
    a.step(60)
    bare_space = World(default_level())
    bare_space.step(60)
    sp = bare_space.space

    def bare():
        for _ in range(4):
            sp.step(1 / 240)

    add("rope work", side_by_side({"no rope": a.step, "50-point spring rope": _swinger(b),
                                   "bare pymunk space (no World)": bare}, frames, k), "no rope")
    # corner query
    level = scenes.lattice_level(96 if quick else 192)
    anchor = (6.0, (level.solid.shape[0] - 4) * 0.5)
    ws = {}
    for q in ("grid", "scan"):
        th = math.radians(50)
        w = World(level, {"rope.type": "straight"}, (anchor[0] + 5 * math.sin(th), anchor[1] - 5 * math.cos(th)),
                  options=WorldOptions(corner_query=q))
        assert w.attach(anchor).ok
        ws[q] = w
    add(f"corner_query (straight rope, {len(ws['grid'].corners)} corners)",
        side_by_side({"grid": ws["grid"].step, "scan": ws["scan"].step}, frames, k), "grid")
    # rerun
    try:
        import rerun as rr

        from ..adapters.rerun_log import RerunObserver
    except Exception as e:  # noqa: BLE001 - a broken optional adapter skips its rows, not the benchmark
        notes.append(f"Rerun rows skipped: the adapter could not be imported ({type(e).__name__}: {e})")
        return rows, notes

    class EveryFrame(RerunObserver):
        """The adapter, plus the static blocks re-logged as ordinary data every frame."""

        def on_step(self, world, events=(), step_time=None):
            super().on_step(world, events, step_time)
            blocks = world.level.blocks
            mins = np.array([[b.x0, b.y0] for b in blocks], dtype=np.float32)
            sizes = np.array([[b.x1 - b.x0, b.y1 - b.y0] for b in blocks], dtype=np.float32)
            self.rec.set_time("step", sequence=world.steps)
            self.rec.log("/world/blocks", rr.Boxes2D(mins=mins, sizes=sizes))

    worlds = {name: default_scene() for name in ("logging off", "static once", "static every frame")}
    obs = {"static once": RerunObserver.to_file(os.path.join(tmp, "once.rrd")),
           "static every frame": EveryFrame.to_file(os.path.join(tmp, "every.rrd"))}
    steppers = {}
    for name, w in worlds.items():
        sw = _swinger(w)
        ob = obs.get(name)
        if ob is None:
            steppers[name] = sw
            continue
        ob.on_start(w, None)

        def st(w=w, sw=sw, ob=ob):
            sw()
            ob.on_step(w, w.pop_events())
        steppers[name] = st
    add("rerun logging (50-point spring rope, to .rrd)", side_by_side(steppers, frames, k), "logging off")
    for ob, w in zip(obs.values(), list(worlds.values())[1:]):
        try:
            ob.on_end(w)
        except Exception:  # noqa: BLE001
            pass
    return rows, notes


def goal_default_scene(quick: bool) -> dict:
    """The headless default scene with a 50-point spring rope: real-time factor on one core."""
    w = default_scene()
    step = _swinger(w)
    for _ in range(30):
        step()
    k = 3 if quick else 10
    frames = 30 if quick else 60
    times = [_chunk_time(step, frames) for _ in range(k)]
    assert w.rope is not None, "the rope was lost"
    return {"points": len(w.rope.points()), "segment_length": w.params["rope.segment_length"],
            "us_per_step_min": min(times) * 1e6, "us_per_step_median": float(np.median(times)) * 1e6,
            "rtf_best": 1 / (60 * min(times)), "rtf_median": 1 / (60 * float(np.median(times)))}


def _fit(rows, measure, variant):
    sel = [r for r in rows if r["measure"] == measure and r["variant"] == variant]
    x = np.array([r["x"] for r in sel], dtype=float)
    y = np.array([r["us_per_step"] for r in sel])
    if len(x) < 2:
        return {}
    A = np.column_stack((np.ones_like(x), x))
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    pred = A @ coef
    r2 = 1 - np.sum((y - pred) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-30)
    slope_loglog = np.polyfit(np.log(x), np.log(y), 1)[0]
    return {"measure": measure, "variant": variant, "intercept_us": coef[0], "per_unit_us": coef[1], "r2": r2,
            "loglog_slope": slope_loglog, "last_over_first": y[-1] / y[0], "x_ratio": x[-1] / x[0]}


def run(out_dir, quick: bool = False, quiet: bool = False) -> dict:
    rows, notes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        parts = [("segments", lambda: segments(quick)), ("level size", lambda: level_size(quick)),
                 ("ropes", lambda: ropes(quick)), ("skips", lambda: skips(quick, tmp))]
        for name, fn in R.progress(parts, "scaling", quiet=quiet):
            out = fn()
            if isinstance(out, tuple):
                rows += out[0]
                notes += out[1]
            else:
                rows += out
    goal = goal_default_scene(quick)
    fits = [f for f in (_fit(rows, "segments", v) for v in ("spring", "rigid", "pymunk-pin (4 substeps)")) if f]
    fits += [f for f in (_fit(rows, "level size", v) for v in
                         ("spring", "straight", "straight scan", "spring per-tile shapes")) if f]
    fits += [f for f in (_fit(rows, "ropes", v) for v in ("N worlds", "N ropes in one space")) if f]
    R.write_csv(out_dir / "scaling.csv", rows)
    R.write_csv(out_dir / "scaling_fits.csv", fits)
    if not quick:
        plot(out_dir, rows)
    return {"rows": rows, "fits": fits, "goal": goal, "notes": notes, "markdown": markdown(rows, fits, goal, notes)}


def plot(out_dir, rows) -> None:
    plt = R.plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for ax, measure, xlabel in zip(axes, ("segments", "level size", "ropes"),
                                   ("segments", "tiles in the level", "ropes (N)")):
        sel = [r for r in rows if r["measure"] == measure]
        for v in dict.fromkeys(r["variant"] for r in sel):
            rr_ = [r for r in sel if r["variant"] == v]
            ax.plot([r["x"] for r in rr_], [r["us_per_step"] for r in rr_], "o-", label=v)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("µs per 1/60 s step (min of k)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(f"cost vs {measure}")
    fig.tight_layout()
    fig.savefig(out_dir / "scaling.png", dpi=110)
    plt.close(fig)


def markdown(rows, fits, goal, notes) -> str:
    lines = ["### Scaling: cost per step", ""]
    for measure in ("segments", "level size", "ropes"):
        sel = [r for r in rows if r["measure"] == measure]
        xs = list(dict.fromkeys(r["x"] for r in sel))
        vs = list(dict.fromkeys(r["variant"] for r in sel))
        table = []
        for x in xs:
            row = {"x": x}
            for v in vs:
                m = [r for r in sel if r["x"] == x and r["variant"] == v]
                row[v] = m[0]["us_per_step"] if m else ""
            g = [r.get("grid") for r in sel if r["x"] == x and r.get("grid")]
            if g:
                row["x"] = f"{x} ({g[0]})"
            table.append(row)
        lines += [f"µs per 1/60 s step against {measure}:", "", R.md_table(table, ["x"] + vs, [measure] + vs), ""]
    lines += ["Fits (µs = intercept + per_unit · x; log-log slope 1 = linear, 0 = flat):", "",
              R.md_table(fits, ["measure", "variant", "intercept_us", "per_unit_us", "r2", "loglog_slope",
                                "last_over_first", "x_ratio"]), ""]
    lines += ["### Skip what the scene doesn't need (ratio = cost / first variant's, side by side)", ""]
    sk = [r for r in rows if r["measure"] not in ("segments", "level size", "ropes")]
    lines.append(R.md_table(sk, ["measure", "variant", "us_per_step", "rtf", "ratio"],
                            ["measure", "variant", "µs/step", "× real time", "ratio"]))
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    lines += ["", "### Goal: headless default scene, 50-point spring rope, 60 Hz, one core", "",
              R.md_table([goal], ["points", "segment_length", "us_per_step_min", "us_per_step_median", "rtf_best",
                                  "rtf_median"],
                         ["points", "segment length (m)", "µs/step (min)", "µs/step (median)",
                          "× real time (best chunk)", "× real time (median chunk)"])]
    return "\n".join(lines)
