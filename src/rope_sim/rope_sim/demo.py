"""The demo: ``python -m rope_sim.demo [--out artifacts/demo.rrd]`` (what ``make demo`` runs).

Runs the ``scenarios/demo_*.yaml`` files headless -- the avatar walks, jumps, fires, swings, reels
and lets go on each rope type (spring, rigid, straight) in the default level -- and records them
into ONE Rerun file, one recording per scenario (pick one in the viewer's Recordings panel), plus
the JSON results (summary and events of each run) beside it. It ends by printing the command that
opens the file in the viewer from where it was run (e.g. ``.venv/bin/rerun artifacts/demo.rrd``).

No window, no ROS, no network: only files under the output folder are written.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import shlex
import shutil
import subprocess
import sys
import time

DEFAULT_OUT = os.path.join("artifacts", "demo.rrd")


def _demo_scenarios() -> list[str]:
    from .paths import repo_or_share_dir

    return sorted(glob.glob(os.path.join(str(repo_or_share_dir("scenarios")), "demo_*.yaml")))


def _rerun_cli() -> str | None:
    try:
        import rerun_cli

        exe = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
        if os.access(exe, os.X_OK):
            return exe
    except ImportError:
        pass
    return shutil.which("rerun")


def viewer_command(path: str) -> str:
    """A shell command that opens ``path`` in the Rerun viewer, typed in the current folder.

    The viewer comes with rerun-sdk into this interpreter's environment (``.venv/bin``), which
    is usually not on PATH: then the command names it by its path.
    """
    here = os.path.join(sys.prefix, "bin", "rerun")
    found = shutil.which("rerun")
    if os.access(here, os.X_OK) and not (found and os.path.samefile(found, here)):
        rel = os.path.relpath(here)
        exe = rel if not rel.startswith("..") else here
        exe = exe if os.sep in exe else os.path.join(".", exe)
    elif found:
        exe = "rerun"
    else:
        return f"{shlex.quote(sys.executable)} -m rerun {shlex.quote(path)}"
    return f"{shlex.quote(exe)} {shlex.quote(path)}"


def merge_recordings(parts: list[str], out: str) -> None:
    """Write the recordings of ``parts`` (each an .rrd) into the one file ``out``, each kept apart."""
    if len(parts) == 1:
        os.replace(parts[0], out)
        return
    exe = _rerun_cli()
    if exe is None:
        raise OSError("cannot merge the demo recordings: the rerun CLI (rerun-sdk) is not installed")
    tmp = out + ".tmp"
    proc = subprocess.run([exe, "rrd", "merge", *parts, "-o", tmp], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)
    if proc.returncode != 0:
        raise OSError(f"rerun rrd merge failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    os.replace(tmp, out)
    for p in parts:
        os.remove(p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="demo", description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", help="scenario files (default: scenarios/demo_*.yaml)")
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"the recording to write (default: {DEFAULT_OUT})")
    ap.add_argument("--json", help="the results to write (default: the --out path with .json)")
    args = ap.parse_args(argv)

    from .adapters.rerun_log import RecordingError, RerunObserver
    from .core.scenario import ScenarioError, load_scenario, run

    out = args.out
    json_path = args.json or os.path.splitext(out)[0] + ".json"
    files = args.scenarios or _demo_scenarios()
    if not files:
        print("demo: error: no scenarios/demo_*.yaml found", file=sys.stderr)
        return 2
    try:
        scenarios = [load_scenario(f) for f in files]
    except ScenarioError as e:
        print(f"demo: error: {e}", file=sys.stderr)
        return 2
    folder = os.path.dirname(os.path.abspath(out))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        print(f"demo: error: cannot create {folder}: {e.strerror}", file=sys.stderr)
        return 2

    wall0 = time.perf_counter()
    parts, results, lines = [], [], []
    for scn in scenarios:
        name = os.path.splitext(os.path.basename(scn.path))[0]
        part = os.path.join(folder, f".{os.path.basename(out)}.{name}.part.rrd")
        try:
            ob = RerunObserver.to_file(part, name=name)
        except RecordingError as e:
            print(f"demo: error: {e}", file=sys.stderr)
            return 2
        try:
            res = run(scn, [ob])
        except ScenarioError as e:
            ob.close()
            print(f"demo: error: {e}", file=sys.stderr)
            return 2
        parts.append(part)
        s = res["summary"]
        kinds: dict[str, int] = {}
        for ev in res["events"]:
            kinds[ev["kind"]] = kinds.get(ev["kind"], 0) + 1
        end = res["samples"][-1]["avatar"]
        lines.append(f"  {name:<14} {s['steps']} steps, {s['sim_seconds']:.1f} s simulated in "
                     f"{s['wall_seconds']:.2f} s with logging; events: "
                     + ", ".join(f"{k} x{n}" for k, n in kinds.items())
                     + f"; avatar ends at ({end['x']:.2f}, {end['y']:.2f}) m")
        results.append({"name": name, "description": scn.description.strip(), **res,
                        "logging": {"step_wall_seconds": ob.step_seconds, "log_wall_seconds": ob.log_seconds}})
    try:
        merge_recordings(parts, out)
        tmp = json_path + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"recording": os.path.abspath(out), "runs": results}, f, indent=1)
        os.replace(tmp, json_path)
    except OSError as e:
        print(f"demo: error: {e}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - wall0
    print(f"rope_sim demo: {len(parts)} recording(s) in {wall:.1f} s")
    print("\n".join(lines))
    print(f"recording: {out}  (one recording per scenario: pick one in the viewer's Recordings panel)")
    print(f"results:   {json_path}")
    print(f"open it with:  {viewer_command(out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
