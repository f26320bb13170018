"""Soak test of the pure core: ``python -m rope_sim.tools.soak [--steps N] [--quick] [--out PATH]``.

Runs ``--steps`` fixed steps (default 1 000 000, ``--quick``: 20 000) of a World on
levels/default.tmx in a fixed cycle of 300 steps (5 s simulated): aim up and fire, reel in,
pay out, swing, release, fall and land; every cycle uses the next rope model (spring, rigid,
straight), and three cycles in four start with a reset to the spawn (under the block the rope
catches); the fourth fires from wherever the avatar landed (often rejected: too far). Every ``total/samples`` steps it
records the process's resident memory (RSS, psutil or /proc) and the space's body/shape/constraint
counts; after every release it records the counts, which must be back at the World's baseline.

Then the rest check: reset, no input, let the avatar settle for 2 s, and measure how far it moves
over ``--rest-steps`` more steps (a resting avatar must not drift: < 1e-6 m), once with sleeping
allowed (the default) and once with sleeping switched off (WorldOptions(allow_sleep=False)), so
the contact solver itself is measured too.

Writes a Markdown summary with the JSON of the numbers to ``--out`` (default
bench/results/soak.md in the repository) and prints one line per sample. Exit status 1 when a
check failed (faults, counts not at baseline, drift, RSS growth above --max-rss-growth-mb).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Any

CYCLE = 300  # steps per fire/reel/release cycle
KINDS = ("spring", "rigid", "straight")
DRIFT_LIMIT_M = 1e-6


def rss_bytes() -> int:
    """Resident set size of this process now (not the peak)."""
    try:
        import psutil

        return int(psutil.Process().memory_info().rss)
    except ImportError:  # pragma: no cover - psutil is in the venv
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _default_out() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.abspath(os.path.join(here, "..", "..", "..", ".."))
    return os.path.join(repo, "bench", "results", "soak.md")


def _level():
    from rope_sim.core.level import load_level
    from rope_sim.paths import find_level

    return load_level(find_level("default"))


def _finite(world) -> bool:
    b = world.avatar.body
    return all(math.isfinite(v) for v in (b.position.x, b.position.y, b.velocity.x, b.velocity.y))


def rest_drift(level, allow_sleep: bool, rest_steps: int) -> float:
    """Largest distance (m) a resting avatar moves from where it settled, over rest_steps steps."""
    from rope_sim.core.world import World, WorldOptions

    world = World(level, options=WorldOptions(allow_sleep=allow_sleep))
    world.step(120)  # 2 s: land and settle
    x0, y0 = world.avatar.body.position
    worst = 0.0
    chunk = max(1, rest_steps // 100)
    done = 0
    while done < rest_steps:
        n = min(chunk, rest_steps - done)
        world.step(n)
        done += n
        x, y = world.avatar.body.position
        worst = max(worst, math.hypot(x - x0, y - y0))
    return worst


def run(steps: int = 1_000_000, out: str | None = None, samples: int = 50, rest_steps: int = 60_000,
        max_rss_growth_mb: float = 20.0, echo=None) -> dict[str, Any]:
    """Run the soak; returns the summary (also written to ``out`` as Markdown + JSON)."""
    from rope_sim.core.world import World

    echo = echo or (lambda *_: None)
    level = _level()
    world = World(level)
    baseline = world.counts()
    every = max(1, steps // max(1, samples))
    warm = min(steps // 10, 20_000)  # RSS reference point: after warm-up (imports, buffers, caches)
    rss_start = rss_bytes()
    rss_warm = None
    stats = {"fires": 0, "attached": 0, "releases": 0, "faults": 0, "snapped": 0, "resets": 0,
             "non_finite": 0}
    per_kind = {k: 0 for k in KINDS}
    counts_at_release: list[dict] = []
    distinct_release_counts: set = set()
    trace: list[dict] = []
    t0 = time.perf_counter()
    cycle = 0
    for i in range(steps):
        phase = i % CYCLE
        if phase == 0:
            kind = KINDS[cycle % len(KINDS)]
            if cycle % 4 != 3 and cycle:  # back under the block; every 4th cycle fires from wherever it is
                world.reset()
                stats["resets"] += 1
            world.set_params({"rope.type": kind})
            world.set_input(0.0, 1.0)
            stats["fires"] += 1
            if world.fire().ok:
                stats["attached"] += 1
                per_kind[kind] += 1
            cycle += 1
        elif phase == 1:
            world.set_input(0.0, -1.0)  # reel in
        elif phase == 90:
            world.set_input(0.0, 1.0)  # pay out
        elif phase == 150:
            world.set_input(1.0 if cycle % 2 else -1.0, 0.0)  # swing / walk
        elif phase == 210:
            world.set_input(0.0, 0.0)
            if world.release():
                stats["releases"] += 1
                c = world.counts()
                key = tuple(sorted(c.items()))
                if key not in distinct_release_counts or len(counts_at_release) < 200:
                    counts_at_release.append(c)
                distinct_release_counts.add(key)
        world.step()
        for ev in world.pop_events():
            k = ev["kind"]
            if k in ("rope_fault", "avatar_fault"):
                stats["faults"] += 1
            elif k == "rope_snapped":
                stats["snapped"] += 1
        if not _finite(world):
            stats["non_finite"] += 1
        if i + 1 == warm:
            rss_warm = rss_bytes()
        if (i + 1) % every == 0 or i + 1 == steps:
            c = world.counts()
            row = {"step": i + 1, "wall_s": round(time.perf_counter() - t0, 2), "rss_mb": round(rss_bytes() / 1e6, 2),
                   **c, "rope": world.rope.kind if world.rope is not None else "none"}
            trace.append(row)
            echo(json.dumps(row))
    wall = time.perf_counter() - t0
    rss_end = rss_bytes()
    rss_ref = rss_warm if rss_warm is not None else rss_start
    drift_sleep = rest_drift(level, True, rest_steps)
    drift_awake = rest_drift(level, False, rest_steps)
    summary = {
        "steps": steps, "sim_s": round(world.t, 3), "wall_s": round(wall, 2),
        "steps_per_s": round(steps / wall, 1) if wall > 0 else None,
        **stats, "attached_per_kind": per_kind,
        "baseline_counts": baseline,
        "counts_at_release": counts_at_release,
        "distinct_counts_at_release": len(distinct_release_counts),
        "rss_start_mb": round(rss_start / 1e6, 2), "rss_after_warmup_mb": round(rss_ref / 1e6, 2),
        "rss_end_mb": round(rss_end / 1e6, 2), "rss_growth_mb": round((rss_end - rss_ref) / 1e6, 3),
        "rest_steps": rest_steps, "rest_drift_m": max(drift_sleep, drift_awake),
        "rest_drift_sleeping_m": drift_sleep, "rest_drift_awake_m": drift_awake,
        "trace": trace,
    }
    problems = []
    if stats["faults"] or stats["non_finite"]:
        problems.append(f"{stats['faults']} faults, {stats['non_finite']} non-finite steps")
    if any(c != baseline for c in counts_at_release):
        problems.append("counts after a release differ from the baseline")
    if summary["rest_drift_m"] >= DRIFT_LIMIT_M:
        problems.append(f"resting avatar drifted {summary['rest_drift_m']:.3g} m")
    if summary["rss_growth_mb"] >= max_rss_growth_mb:
        problems.append(f"RSS grew {summary['rss_growth_mb']:.1f} MB")
    summary["problems"] = problems
    summary["ok"] = not problems
    if out:
        write_markdown(summary, out)
    return summary


def write_markdown(summary: dict, path: str) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    s = summary
    lines = [
        "# Soak: pure core on levels/default.tmx",
        "",
        f"Command: `python -m rope_sim.tools.soak --steps {s['steps']}`  ",
        f"Result: **{'OK' if s['ok'] else 'FAILED: ' + '; '.join(s['problems'])}**",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| steps (simulated time) | {s['steps']:,} ({s['sim_s']:,.0f} s) |",
        f"| wall time | {s['wall_s']:,.1f} s ({s['steps_per_s']:,.0f} steps/s) |",
        f"| fires / attached / releases / resets | {s['fires']} / {s['attached']} / {s['releases']} / {s['resets']} |",
        f"| attached per rope model | {', '.join(f'{k} {v}' for k, v in s['attached_per_kind'].items())} |",
        f"| faults / non-finite steps / snapped | {s['faults']} / {s['non_finite']} / {s['snapped']} |",
        f"| body/shape/constraint counts after every release | {s['distinct_counts_at_release']} distinct value(s); "
        f"baseline {s['baseline_counts']} |",
        f"| RSS start / after warm-up / end | {s['rss_start_mb']:.1f} / {s['rss_after_warmup_mb']:.1f} / "
        f"{s['rss_end_mb']:.1f} MB (growth after warm-up {s['rss_growth_mb']:+.2f} MB) |",
        f"| resting avatar drift over {s['rest_steps']:,} steps | sleeping allowed {s['rest_drift_sleeping_m']:.3g} m, "
        f"sleeping off {s['rest_drift_awake_m']:.3g} m (limit {DRIFT_LIMIT_M:g} m) |",
        "",
        "Samples (step, wall s, RSS MB, bodies, shapes, constraints, rope):",
        "",
        "| step | wall s | RSS MB | bodies | shapes | constraints | rope |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in s["trace"]:
        lines.append(f"| {r['step']:,} | {r['wall_s']} | {r['rss_mb']} | {r['bodies']} | {r['shapes']} | "
                     f"{r['constraints']} | {r['rope']} |")
    small = {k: v for k, v in s.items() if k not in ("trace", "counts_at_release")}
    lines += ["", "```json", json.dumps(small, indent=1), "```", ""]
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="soak", description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="fixed steps to run (default 1000000)")
    ap.add_argument("--quick", action="store_true", help="20000 steps and a short rest check (for tests)")
    ap.add_argument("--out", default=None, help="Markdown summary (default bench/results/soak.md)")
    ap.add_argument("--samples", type=int, default=50, help="RSS/count samples over the run")
    ap.add_argument("--rest-steps", type=int, default=None, help="steps of the rest-drift check")
    ap.add_argument("--max-rss-growth-mb", type=float, default=20.0)
    args = ap.parse_args(argv)
    steps = args.steps if args.steps is not None else (20_000 if args.quick else 1_000_000)
    if steps <= 0:
        ap.error("--steps must be positive")
    rest = args.rest_steps if args.rest_steps is not None else (3_000 if args.quick else 60_000)
    out = args.out or _default_out()
    s = run(steps, out, args.samples, rest, args.max_rss_growth_mb, echo=print)
    print(f"soak: {s['steps']} steps in {s['wall_s']} s; {s['attached']}/{s['fires']} fires attached, "
          f"{s['releases']} releases, {s['faults']} faults; RSS growth {s['rss_growth_mb']:+.2f} MB; "
          f"rest drift {s['rest_drift_m']:.3g} m; {'OK' if s['ok'] else 'FAILED: ' + '; '.join(s['problems'])}"
          f"; summary in {out}", file=sys.stderr)
    return 0 if s["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
