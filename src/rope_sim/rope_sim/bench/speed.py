"""Speed: the figures users notice, side by side in one run (issue 14, item 6).

- ``demos``: the three demo scenarios' real-time factor headless, without and with an ``.rrd``
  recording (the scenario runner's own figure, kernels compiled and cached first);
- ``chains``: our chain ropes (spring, rigid) against the pymunk PinJoint chain and Box2D's
  distance-joint chain with the same links, rate and substeps, as cost ratios per frame. Every
  engine runs in a bare space: ours is its World's pymunk space and rope stepped without the
  World's per-frame glue (``CoreSim(bare=True)``); ours inside the World is reported beside it;
- ``startup``: import + warm-up wall time of a fresh process with an empty ``NUMBA_CACHE_DIR``
  (first start: compiles), again with the same directory (cached start), and with the JIT off;
- ``resting``: a rope hanging still (``scenes.hanging``, settled for REST_SETTLE_S) against the
  same rope swinging (``scenes.pendulum``), side by side inside the World, spring and rigid: the
  cost ratio, and the tension the resting rope holds against the avatar's weight;
- ``sim``: the ``sim`` node's CPU share and achieved real-time factor (``speed_sim.py``).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .. import scenes
from . import baselines as B
from . import report as R

KINDS = ("spring", "rigid", "straight")
DEMOS = ("demo_spring", "demo_rigid", "demo_straight")
LINKS = (25, 50, 100, 200)
CHAIN_LENGTH = 10.0  # m, released at 60°: the scaling benchmark's pendulum
FINE = {"length": 12.0, "segment": 0.1, "rate": 240, "substeps": 2}  # the 0.1 m rope
PIN_ITERATIONS, BOX2D_ITERATIONS = 10, 8  # each engine's usual solver budget (Box2D: + 3 position)

GOAL_DEMO_RTF, GOAL_DEMO_RTF_RRD = 200.0, 60.0
GOAL_CHAIN_RATIO = 1.5  # our chain / the PinJoint chain, at 50 and 200 links
GOAL_FINE_RTF = 25.0
GOAL_COMPILE_S, GOAL_CACHED_S = 20.0, 1.0
GOAL_REST_RATIO = 0.3  # a rope hanging still / the same rope swinging, per frame
REST_WEIGHT_TOL = 1e-4  # |tension / weight - 1| of the resting rope: the settling projection's accuracy
REST_SETTLE_S = 10.0  # s the hanging rope settles before it is timed


def warm_up(kinds=KINDS) -> str:
    """Compile (or load from the cache) the kernels of each rope model; returns how."""
    from ..core import ropes

    fn = getattr(ropes, "warm_up", None)
    if fn is not None:
        fn(*kinds)  # (all at once: what the cache lacks compiles side by side)
    else:  # until the core has its own warm-up: a short swing runs every kernel it needs
        for kind in kinds:
            scenes.pendulum(kind, 6.0, 60.0).step(10)
    return "rope_sim.core.ropes.warm_up" if fn is not None else "a 10-frame swing per model"


# --------------------------------------------------------------------------------------------
def demos(quick: bool, scratch: Path) -> list[dict]:
    """Each demo's real-time factor without and with recording: best of k alternating runs."""
    from ..adapters.rerun_log import RerunObserver
    from ..core.scenario import load_scenario, run
    from ..paths import repo_or_share_dir

    folder = Path(repo_or_share_dir("scenarios"))
    k = 1 if quick else 3
    best: dict = {}
    for _ in range(k):
        for name in DEMOS:
            for rec in (False, True):
                scn = load_scenario(str(folder / f"{name}.yaml"))
                obs = [RerunObserver.to_file(str(scratch / f"{name}.rrd"))] if rec else []
                s = run(scn, obs)["summary"]
                key = (name, rec)
                best[key] = max(best.get(key, 0.0), s["real_time_factor"] or 0.0)
    return [{"part": "demos", "case": name, "variant": "with .rrd" if rec else "headless", "rtf": v,
             "runs": k} for (name, rec), v in best.items()]


# --------------------------------------------------------------------------------------------
def _chain_steppers(n: int, length: float, rate: int, substeps: int) -> dict:
    from ..core.params import core_defaults

    d = core_defaults()
    seg = length / n
    params = {"rope.segment_length": seg, "physics.rate": rate, "physics.substeps": substeps}
    th = math.radians(60.0)
    anchor = complex(*scenes.ANCHOR)
    end = anchor + length * complex(math.sin(th), -math.cos(th))
    z0, rest = B.chain_geometry(anchor, end, n)
    out = {}
    for kind in ("spring", "rigid"):
        out[f"{kind} (bare)"] = B.CoreSim(scenes.pendulum(kind, length, 60.0, params), bare=True)
        out[f"{kind} (World)"] = B.CoreSim(scenes.pendulum(kind, length, 60.0, params))
    common = {"rate": rate, "substeps": substeps}
    mr, ma = d["rope.mass"], d["avatar.mass"]  # the core's defaults, as our ropes have them
    out["pymunk-pin"] = B.make_chain("pymunk-pin", z0, rest, mr / n, ma, {**common, "iterations": PIN_ITERATIONS},
                                     2e4, 0.0)
    out["box2d"] = B.make_chain("box2d", z0, rest, mr / n, ma, {**common, "iterations": BOX2D_ITERATIONS}, 2e4, 0.0)
    return out


def chains(quick: bool) -> list[dict]:
    """µs per frame of each chain, side by side (alternating chunks, min of k), and the ratios."""
    from .scaling import side_by_side

    cases = [(n, CHAIN_LENGTH, 60, 2) for n in LINKS]
    cases.append((int(round(FINE["length"] / FINE["segment"])), FINE["length"], FINE["rate"], FINE["substeps"]))
    if quick:
        cases = [cases[0], cases[-1]]
    rows = []
    for n, length, rate, sub in R.progress(cases, "speed: chains", quiet=True):
        sims = _chain_steppers(n, length, rate, sub)
        for s in sims.values():
            if isinstance(s, B.CoreSim):
                s.substeps_taken = 0
        t = side_by_side({k: s.step for k, s in sims.items()}, frames=10 if quick else 20, k=3 if quick else 7)
        pin, box = t["pymunk-pin"], t["box2d"]
        for name, v in t.items():
            s = sims[name]
            row = {"part": "chains", "case": f"{n} links, {rate} Hz x {sub}", "links": n, "rate": rate,
                   "substeps": sub, "variant": name, "us_per_frame": v * 1e6, "rtf": 1.0 / (rate * v),
                   "vs_pin": v / pin, "vs_box2d": v / box}
            if isinstance(s, B.CoreSim) and s.bare:
                row["mean_substeps"] = s.substeps_taken / max(1, s.world.steps)
            rows.append(row)
    return rows


def resting(quick: bool) -> list[dict]:
    """µs per frame of a rope hanging still against the same rope swinging, side by side."""
    from .scaling import side_by_side

    rows = []
    for kind in R.progress(("spring", "rigid"), "speed: resting", quiet=True):
        rest, swing = scenes.hanging(kind), scenes.pendulum(kind)
        rate = rest.params["physics.rate"]
        settle = int(round(REST_SETTLE_S * rate))
        rest.step(settle)
        skipped = rest.rest_frames
        t = side_by_side({"resting": rest.step, "swinging": swing.step}, frames=60, k=4 if quick else 10)
        weight = rest.avatar.mass * abs(rest.space.gravity[1])
        rows.append({"part": "resting", "case": f"{kind}, 6 m, {rate} Hz x {rest.params['physics.substeps']}",
                     "variant": kind, "us_resting": t["resting"] * 1e6, "us_swinging": t["swinging"] * 1e6,
                     "ratio": t["resting"] / t["swinging"], "tension_weight": rest.rope.tension / weight,
                     "weight_off": abs(rest.rope.tension / weight - 1.0),
                     "skipped_share": (rest.rest_frames - skipped) / max(1, rest.steps - settle)})
    return rows


# --------------------------------------------------------------------------------------------
_START = """
import json, os, time
t0 = time.perf_counter()
import rope_sim.core.world
from rope_sim.bench.speed import warm_up
how = warm_up({kinds!r})
print(json.dumps({{"seconds": time.perf_counter() - t0, "how": how}}))
"""


def _start_once(env: dict, kinds) -> dict:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _START.format(kinds=tuple(kinds))], env=env, capture_output=True,
                         text=True, timeout=600)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"start-up probe failed:\n{out.stderr[-2000:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    return {"import_warm_s": res["seconds"], "process_s": wall, "how": res["how"]}


def startup(quick: bool) -> list[dict]:
    """First start (empty NUMBA_CACHE_DIR), cached start (same dir), JIT off: import + warm-up."""
    kinds = ("spring",) if quick else KINDS
    k = 1 if quick else 3  # the cached and JIT-off starts: best of k (the first start happens once)
    rows = []
    with tempfile.TemporaryDirectory(prefix="rope_sim_numba_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, ROPE_SIM_JIT="1")
        rows.append({"part": "startup", "case": "+".join(kinds), "variant": "first start (empty cache)",
                     **_start_once(env, kinds)})
        for variant, e in (("cached start", env), ("JIT off", dict(env, ROPE_SIM_JIT="0"))):
            runs = [_start_once(e, kinds) for _ in range(k)]
            best = min(runs, key=lambda r: r["import_warm_s"])
            rows.append({"part": "startup", "case": "+".join(kinds), "variant": variant, **best, "runs": k})
    off = rows[2]["import_warm_s"]
    for r in rows:
        r["over_jit_off_s"] = r["import_warm_s"] - off
    return rows


# --------------------------------------------------------------------------------------------
def _part(part: str, quick: bool, scratch: Path) -> list[dict]:
    if part == "demos":
        return demos(quick, scratch)
    if part == "chains":
        return chains(quick)
    if part == "startup":
        return startup(quick)
    if part == "resting":
        return resting(quick)
    if part == "sim":
        from . import speed_sim

        return speed_sim.run(quick, scratch)
    raise KeyError(part)


PARTS = ("demos", "chains", "resting", "startup", "sim")


def run(out_dir, quick: bool = False, quiet: bool = False, parts=PARTS) -> dict:
    rows: list[dict] = []
    how = warm_up()
    with tempfile.TemporaryDirectory(prefix="rope_sim_speed_") as tmp:
        scratch = Path(tmp)
        for part in R.progress(parts, "speed", quiet=quiet):
            try:
                rows += _part(part, quick, scratch)
            except Exception as e:  # noqa: BLE001 - one part failing (no ROS here, a sim that did not start) keeps the others
                rows.append({"part": part, "case": "failed", "variant": f"{type(e).__name__}: {e}"[:2000]})
    R.write_csv(out_dir / "speed.csv", rows, ["part", "case", "variant", "rtf", "us_per_frame", "vs_pin",
                                               "vs_box2d", "import_warm_s", "process_s", "cpu_share"])
    plot(out_dir, rows)
    md = markdown(rows, how)
    (out_dir / "speed.md").write_text(md + "\n")
    return {"rows": rows, "markdown": md, "warm_up": how}


def checks(rows: list[dict]) -> list[dict]:
    """The issue's speed goals against this run (all timing: reported, not asserted, in --quick)."""
    out = [{"check": f"speed part '{r['part']}' ran", "value": "failed", "limit": "ran", "met": False,
            "note": r["variant"]} for r in rows if r.get("case") == "failed"]
    rows = [r for r in rows if r.get("case") != "failed"]
    for r in (r for r in rows if r["part"] == "demos"):
        lim = GOAL_DEMO_RTF_RRD if r["variant"] == "with .rrd" else GOAL_DEMO_RTF
        out.append({"check": f"{r['case']} {r['variant']}: real-time factor", "value": r["rtf"], "limit": f">= {lim:g}",
                    "met": r["rtf"] >= lim, "timing": True})
    for r in (r for r in rows if r["part"] == "chains" and r["variant"].endswith("(World)")):
        if r["rate"] == FINE["rate"]:  # headless as users run it: inside the World
            out.append({"check": f"0.1 m rope, 12 m, {r['case']}, {r['variant']}: real-time factor",
                        "value": r["rtf"], "limit": f">= {GOAL_FINE_RTF:g}", "met": r["rtf"] >= GOAL_FINE_RTF,
                        "timing": True})
    for r in (r for r in rows if r["part"] == "chains" and r["variant"].endswith("(bare)")):
        if r["rate"] == 60 and r["links"] in (50, 200):
            out.append({"check": f"{r['variant']} chain / PinJoint chain, {r['case']}", "value": r["vs_pin"],
                        "limit": f"<= {GOAL_CHAIN_RATIO:g}", "met": r["vs_pin"] <= GOAL_CHAIN_RATIO, "timing": True,
                        "note": f"{r['us_per_frame']:.3g} µs/frame, {r.get('mean_substeps', math.nan):.3g} substeps"})
    for r in (r for r in rows if r["part"] == "resting"):
        out.append({"check": f"resting / swinging rope, {r['case']}: cost per frame", "value": r["ratio"],
                    "limit": f"<= {GOAL_REST_RATIO:g}", "met": r["ratio"] <= GOAL_REST_RATIO, "timing": True,
                    "note": f"{r['us_resting']:.3g} against {r['us_swinging']:.3g} µs/frame"})
        off = r["weight_off"]
        out.append({"check": f"resting rope, {r['case']}: |tension / weight − 1|", "value": off,
                    "limit": f"<= {REST_WEIGHT_TOL:g}", "met": off <= REST_WEIGHT_TOL})
    st = {r["variant"]: r for r in rows if r["part"] == "startup"}
    if st:
        first, cached = st["first start (empty cache)"], st["cached start"]
        out.append({"check": "first start: compile time (first − cached start)",
                    "value": first["import_warm_s"] - cached["import_warm_s"], "limit": f"<= {GOAL_COMPILE_S:g} s",
                    "met": first["import_warm_s"] - cached["import_warm_s"] <= GOAL_COMPILE_S, "timing": True})
        out.append({"check": "cached start: added over the JIT off", "value": cached["over_jit_off_s"],
                    "limit": f"<= {GOAL_CACHED_S:g} s", "met": cached["over_jit_off_s"] <= GOAL_CACHED_S,
                    "timing": True})
    from . import speed_sim

    out += speed_sim.checks([r for r in rows if r["part"] == "sim"])
    return out


# --------------------------------------------------------------------------------------------
def markdown(rows: list[dict], how: str) -> str:
    lines = [f"### Speed (kernels warmed first by {how})", ""]
    for r in (r for r in rows if r.get("case") == "failed"):
        lines += [f"Part `{r['part']}` failed: {r['variant']}", ""]
    rows = [r for r in rows if r.get("case") != "failed"]
    d = [r for r in rows if r["part"] == "demos"]
    if d:
        table = {}
        for r in d:
            table.setdefault(r["case"], {"case": r["case"]})[r["variant"]] = r["rtf"]
        lines += ["Demo scenarios, the scenario runner's real-time factor (best of "
                  f"{d[0]['runs']} alternating runs):", "",
                  R.md_table(list(table.values()), ["case", "headless", "with .rrd"]), ""]
    c = [r for r in rows if r["part"] == "chains"]
    if c:
        lines += ["Chains released at 60°, µs per frame side by side (min over alternating chunks) and the ratio to "
                  f"the pymunk PinJoint chain ({PIN_ITERATIONS} iterations) and Box2D's chain ({BOX2D_ITERATIONS} + 3 "
                  "iterations) of the same links, rate and substeps; `(bare)`: our rope in a bare space like the "
                  "baselines, `(World)`: inside the World:", "",
                  R.md_table(c, ["case", "variant", "us_per_frame", "rtf", "vs_pin", "vs_box2d", "mean_substeps"],
                             ["case", "engine", "µs/frame", "real-time factor", "/ PinJoint", "/ Box2D",
                              "substeps/frame"]), ""]
    rs = [r for r in rows if r["part"] == "resting"]
    if rs:
        lines += [f"A rope hanging still (settled {REST_SETTLE_S:g} s) against the same rope swinging from 60°, "
                  "side by side inside the World, µs per frame (min over alternating chunks):", "",
                  R.md_table(rs, ["case", "us_resting", "us_swinging", "ratio", "weight_off", "skipped_share"],
                             ["rope", "resting", "swinging", "resting / swinging", "|tension / weight − 1|",
                              "share of frames skipped"]), ""]
    s = [r for r in rows if r["part"] == "startup"]
    if s:
        lines += [f"Start-up ({s[0]['case']}): import + warm-up in a fresh process, and the whole process:", "",
                  R.md_table(s, ["variant", "import_warm_s", "over_jit_off_s", "process_s"],
                             ["start", "import + warm-up (s)", "over the JIT off (s)", "process wall (s)"]), ""]
    from . import speed_sim

    lines += speed_sim.markdown([r for r in rows if r["part"] == "sim"])
    return "\n".join(lines)


def plot(out_dir, rows: list[dict]) -> None:
    rows = [r for r in rows if r.get("case") != "failed"]
    plt = R.plt()
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.4))
    ax = axes[0]
    d = [r for r in rows if r["part"] == "demos"]
    names = list(dict.fromkeys(r["case"] for r in d))
    for j, var in enumerate(("headless", "with .rrd")):
        v = [next((r["rtf"] for r in d if r["case"] == n and r["variant"] == var), math.nan) for n in names]
        ax.bar([i + 0.4 * j for i in range(len(names))], v, 0.4, label=var)
    ax.axhline(GOAL_DEMO_RTF, ls="--", lw=0.8, color="C0")
    ax.axhline(GOAL_DEMO_RTF_RRD, ls="--", lw=0.8, color="C1")
    ax.set_xticks([i + 0.2 for i in range(len(names))], [n.replace("demo_", "") for n in names])
    ax.set_yscale("log")
    ax.set_title("demo scenarios (dashed: goals)", fontsize=9)
    ax.set_ylabel("real-time factor")
    ax.legend(fontsize=7)
    ax = axes[1]
    c = [r for r in rows if r["part"] == "chains" and r["rate"] == 60]
    for var in dict.fromkeys(r["variant"] for r in c):
        if var in ("pymunk-pin",):
            continue
        sel = [r for r in c if r["variant"] == var]
        ax.plot([r["links"] for r in sel], [r["vs_pin"] for r in sel], "o-", label=var)
    fine = [r for r in rows if r["part"] == "chains" and r["rate"] == FINE["rate"] and r["variant"] != "pymunk-pin"]
    for i, r in enumerate(fine):
        ax.plot([r["links"]], [r["vs_pin"]], "*", ms=9, color=f"C{i}",
                label=f"{r['variant']}, 0.1 m links at {FINE['rate']} Hz" if i == 0 else None)
    ax.axhline(GOAL_CHAIN_RATIO, ls="--", lw=0.8, color="k")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("links (10 m chain at 60 Hz × 2; ★ the 12 m rope at 240 Hz × 2, same colours)")
    ax.set_ylabel("cost per frame / PinJoint chain's")
    ax.set_title("chains side by side (dashed: goal)", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[2]
    s = [r for r in rows if r["part"] == "startup"]
    ax.bar([r["variant"] for r in s], [r["import_warm_s"] for r in s])
    ax.set_ylabel("import + warm-up (s)")
    ax.set_title("start-up", fontsize=9)
    ax.tick_params(axis="x", labelsize=7)
    ax = axes[3]
    m = [r for r in rows if r["part"] == "sim"]
    ax.bar([r["case"] for r in m], [100 * r["cpu_share"] for r in m])
    for i, r in enumerate(m):
        ax.annotate(f"rtf {r['rtf']:.2f}" if math.isfinite(r.get("rtf", math.nan)) else "", (i, 100 * r["cpu_share"]),
                    ha="center", va="bottom", fontsize=7)
    ax.set_ylabel("% of one core")
    ax.set_title("sim node (labels: achieved real-time factor)", fontsize=9)
    ax.tick_params(axis="x", labelsize=7, rotation=15)
    fig.tight_layout()
    fig.savefig(out_dir / "speed.png", dpi=110)
    plt.close(fig)
