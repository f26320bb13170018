"""Command line of the benchmarks (see the package docstring and docs/bench.md)."""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from . import report as R

GOAL_RIGID_STRETCH = 1e-3  # rigid rope stretch at a 100:1 mass ratio
GOAL_ERROR_RATIO = 0.1  # our error / the seed-faithful baseline's at equal cost
GOAL_RTF = 50.0  # default scene, 50-point spring rope, 60 Hz, one core
QUICK_RIGID_STRETCH, QUICK_PERIOD, QUICK_HOOKE = 5e-3, 1e-2, 2e-2  # the invariants of issue 3


def settled_hooke(seconds: float = 10.0) -> dict:
    """scenes.hanging('spring') at default parameters, released at its rest length: mean stretch
    over the last 2 s against scenes.hooke_stretch."""
    from .. import scenes

    w = scenes.hanging("spring")
    frames = int(seconds / w.dt)
    tail = int(2.0 / w.dt)
    ys = []
    for f in range(frames):
        w.step()
        if f >= frames - tail:
            ys.append(w.avatar.body.position.y)
    p = w.params
    ref = scenes.hooke_stretch(6.0, p["avatar.mass"], p["rope.mass"], p["rope.stiffness"], p["gravity"],
                               len(w.rope.rest))
    stretch = scenes.ANCHOR[1] - float(np.mean(ys)) - 6.0
    return {"stretch": stretch, "hooke": ref, "error": abs(stretch / ref - 1.0)}


def _default_rows(rows, case, model):
    from .accuracy import DEFAULT_SETTINGS

    return [r for r in rows if r["case"] == case and r["model"] == model and r["engine"] == "ours"
            and (r["rate"], r["substeps"], r["iterations"]) == DEFAULT_SETTINGS]


def checks(results: dict, quick: bool) -> list[dict]:
    """Goals (full run) or invariants (quick run): name, value, limit, met."""
    out = []
    acc = results.get("accuracy")
    if acc:
        rows = acc["rows"]
        r = _default_rows(rows, "stretch", "rigid")
        if r:
            lim = QUICK_RIGID_STRETCH if quick else GOAL_RIGID_STRETCH
            out.append({"check": "rigid rope stretch, 100:1, 60° swing, defaults", "value": r[0]["error"],
                        "limit": lim, "met": r[0]["error"] <= lim})
        for model in ("spring", "rigid", "straight"):
            r = _default_rows(rows, "period", model)
            if r:
                out.append({"check": f"period error, {model} rope, defaults", "value": r[0]["error"],
                            "limit": QUICK_PERIOD, "met": r[0]["error"] <= QUICK_PERIOD})
        if not quick:
            for c in acc["comparisons"]:
                if not c["seed_faithful"]:
                    continue
                # "at equal cost": at every point of our front, against the baseline's best run
                # that cost no more (R.budget_ratios); unjudged where it has no run that cheap
                v = c["budget_ratio"]
                met = bool(c["budget_points"] and c["budget_ratio_max"] <= GOAL_ERROR_RATIO) \
                    if c["budget_points"] else None
                parts = []
                if c["budget_points"]:
                    parts.append(f"worst {R.fmt(c['budget_ratio_max'])} over {c['budget_points']} of our settings"
                                 + (f" ({c['budget_exploded']} against exploded baseline runs)"
                                    if c["budget_exploded"] else ""))
                else:
                    parts.append("no baseline run as cheap as any of ours")
                if math.isfinite(c["err_ratio"]):
                    parts.append(f"interpolated fronts: {R.fmt(c['err_ratio'])} [{R.fmt(c['err_ratio_min'])}, "
                                 f"{R.fmt(c['err_ratio_max'])}]")
                if c["note"]:
                    parts.append(c["note"])
                out.append({"check": f">=10x lower error than {c['baseline']} at equal cost: {c['case']}, "
                                     f"{c['model']}", "value": v, "limit": GOAL_ERROR_RATIO, "met": met,
                            "note": "; ".join(parts)})
    if "hooke" in results:
        h = results["hooke"]
        out.append({"check": "spring rope static stretch vs Hooke (hanging, defaults, settled 10 s)",
                    "value": h["error"], "limit": QUICK_HOOKE, "met": h["error"] <= QUICK_HOOKE})
    st = results.get("stability")
    if st:
        from .stability import DEFAULT

        ours = [r for r in st["rows"] if r["engine"] in ("spring", "rigid", "straight")]
        bad = [r for r in ours if r["mark"] != "stable"]
        exploded = [r for r in ours if r["mark"] == "exploded"]

        def where(rs):
            return "; ".join(f"{r['engine']} ratio {r['ratio']} EA {R.fmt(r['stiffness'])} {r['rate']} Hz "
                             f"{r['segments']} seg: {r['why']}" for r in rs)

        at_default = [r for r in ours if all(r[k] == v for k, v in DEFAULT.items())]
        bad_default = [r for r in at_default if r["mark"] != "stable"]
        out.append({"check": "our defaults, default cell (100:1, EA 2e4, 60 Hz, 40 seg): stable",
                    "value": len(bad_default), "limit": 0, "met": not bad_default, "note": where(bad_default)})
        # every other cell: reported, asserted only by the full run's goal (not by --quick)
        out.append({"check": "our defaults: no explosion anywhere in the stress grid", "value": len(exploded),
                    "limit": 0, "met": (not exploded) if not quick else (None if exploded else True),
                    "note": where(exploded)})
        if not quick:
            out.append({"check": "our defaults: stable over the whole grid", "value": len(bad), "limit": 0,
                        "met": not bad, "note": f"{len(bad)} of {len(ours)} cells not stable: " + where(bad)})
            for r in st["long"]:
                if r["engine"] in ("spring", "rigid", "straight"):
                    out.append({"check": f"long run {r['frames']} frames, {r['engine']}, default cell",
                                "value": r["mark"], "limit": "stable", "met": r["mark"] == "stable",
                                "note": r["why"]})
    sp = results.get("speed")
    if sp:
        from . import speed

        out += speed.checks(sp["rows"])
    sc = results.get("scaling")
    if sc:
        g = sc["goal"]
        out.append({"check": "default scene, 50-point spring rope, >= 50x real time (best chunk)",
                    "value": g["rtf_best"], "limit": GOAL_RTF, "met": g["rtf_best"] >= GOAL_RTF,
                    "note": f"median chunk {g['rtf_median']:.3g}x", "timing": True})
        for f in sc["fits"]:
            if f["measure"] == "segments" and f["variant"] in ("spring", "rigid"):
                out.append({"check": f"cost linear in segments ({f['variant']})", "value": f["r2"],
                            "limit": "R² >= 0.98", "met": f["r2"] >= 0.98,
                            "note": f"{f['per_unit_us']:.3g} µs per segment + {f['intercept_us']:.3g} µs; "
                                    f"log-log slope {f['loglog_slope']:.2f}", "timing": True})
            if f["measure"] == "level size" and f["variant"] in ("spring", "straight"):
                out.append({"check": f"cost flat in level size ({f['variant']})", "value": f["last_over_first"],
                            "limit": "<= 1.25", "met": f["last_over_first"] <= 1.25,
                            "note": f"tiles ×{f['x_ratio']:.3g}; log-log slope {f['loglog_slope']:.3f}",
                            "timing": True})
    if quick:  # timings are reported, never asserted: the quick run checks behaviour only
        for r in out:
            if r.get("timing"):
                r["met"] = None
    return out


def summary_markdown(info: dict, results: dict, check_rows: list[dict], quick: bool, wall: float) -> str:
    lines = [f"# rope_sim benchmarks{' (quick)' if quick else ''}", "",
             f"Machine and date: {R.machine_line(info)}. Wall time of this run: {wall:.0f} s.", "",
             "Timings are the minimum over chunks (1 s of simulated time, or k alternating chunks in the "
             "scaling runs): the machine is shared, noise only adds time. Costs are wall seconds per simulated "
             "second (s/s) or µs per 1/60 s step.", "", "## Goals and invariants", ""]
    lines.append(R.md_table(check_rows, ["check", "value", "limit", "met", "note"]))
    for key in ("accuracy", "stability", "scaling", "speed", "sweep"):
        if key in results:
            lines += ["", f"## {key.capitalize()}", "", results[key]["markdown"]]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rope_sim.bench", description=__doc__)
    ap.add_argument("which", choices=("accuracy", "stability", "scaling", "speed", "sweep", "all"))
    ap.add_argument("--quick", action="store_true", help="a few cells of each, asserting the invariants")
    ap.add_argument("--out", default=None,
                    help="output folder (default: <repo>/bench/results, or <repo>/artifacts/bench-quick with --quick)")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    ap.add_argument("--long-frames", type=int, default=None, help="frames of the stability long runs (default 1e5)")
    ap.add_argument("--workers", type=int, default=1,
                    help="worker processes for the stability grid and the accuracy errors (timings stay serial); "
                         "for the sweep part, the workers compared with one (default: all cores, at least 2)")
    args = ap.parse_args(argv)
    out = R.results_dir(args.out, quick=args.quick)
    info = R.machine_info()
    t0 = time.perf_counter()
    results: dict = {}
    which = ("accuracy", "stability", "scaling", "speed") if args.which == "all" else (args.which,)
    if "accuracy" in which:
        from . import accuracy

        results["accuracy"] = accuracy.run(out, quick=args.quick, quiet=args.quiet, workers=args.workers)
        if args.quick:
            results["hooke"] = settled_hooke()
    if "stability" in which:
        from . import stability

        results["stability"] = stability.run(out, quick=args.quick, quiet=args.quiet, long_frames=args.long_frames,
                                             workers=args.workers)
    if "scaling" in which:
        from . import scaling

        results["scaling"] = scaling.run(out, quick=args.quick, quiet=args.quiet)
    if "speed" in which:
        from . import speed

        results["speed"] = speed.run(out, quick=args.quick, quiet=args.quiet)
    if args.which == "sweep":
        from . import sweepbench

        results["sweep"] = sweepbench.run(out, quick=args.quick, quiet=args.quiet, workers=args.workers)
    wall = time.perf_counter() - t0
    rows = checks(results, args.quick) + results.get("sweep", {}).get("checks", [])
    suffix = "_quick" if args.quick else ""
    name = f"summary{suffix}.md" if args.which == "all" else f"summary_{args.which}{suffix}.md"
    (out / name).write_text(summary_markdown(info, results, rows, args.quick, wall))
    print(f"wrote {out / name} ({wall:.0f} s)")
    failed = [r for r in rows if r["met"] is False]
    for r in rows:
        flag = {True: "ok  ", False: "FAIL", None: "n/a "}[r["met"]]
        print(f"  [{flag}] {r['check']}: {R.fmt(r['value'])} (limit {R.fmt(r['limit'])}) {r.get('note', '')}")
    if args.quick and failed:
        print(f"{len(failed)} invariant(s) failed", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
