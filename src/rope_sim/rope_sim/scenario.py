"""Run a scenario headless, without ROS: ``python -m rope_sim.scenario S.yaml --out R.json [--rrd R.rrd]``.

Deterministic: the same file gives bit-identical ``samples`` and ``events``.
On any error in the scenario (or its level) it exits with status 2 and a
message naming the file and the field, and writes nothing.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys

from .core.scenario import ScenarioError, load_scenario, run
from .tools.files import write_json_atomic


def _list_scenarios() -> int:
    from .paths import repo_or_share_dir

    folder = repo_or_share_dir("scenarios")
    for path in sorted(glob.glob(os.path.join(folder, "*.yaml"))):
        try:
            desc = load_scenario(path).description.strip().splitlines()
            first = desc[0] if desc else ""
        except ScenarioError as e:
            first = f"(invalid: {e})"
        print(f"{os.path.relpath(path)}: {first}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scenario", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", help="scenario YAML file")
    ap.add_argument("--out", help="write the result JSON here")
    ap.add_argument("--rrd", help="also record the run to this Rerun .rrd file")
    ap.add_argument("--list", action="store_true", help="list the scenarios shipped in scenarios/")
    args = ap.parse_args(argv)
    if args.list:
        return _list_scenarios()
    if not args.scenario:
        ap.error("a scenario file is required (or --list)")
    try:
        scn = load_scenario(args.scenario)
        observers = []
        if args.rrd:
            from .adapters.rerun_log import RerunObserver

            observers.append(RerunObserver.to_file(args.rrd))
        result = run(scn, observers)
    except (ScenarioError, OSError) as e:
        print(f"scenario: error: {e}", file=sys.stderr)
        return 2
    if args.out:
        try:
            write_json_atomic(args.out, result)
        except OSError as e:
            print(f"scenario: error: cannot write {args.out}: {e.strerror}", file=sys.stderr)
            return 2
    else:
        print(json.dumps(result, indent=1))
    s = result["summary"]
    print(f"scenario: {s['steps']} steps, {s['sim_seconds']:.2f} s simulated in {s['wall_seconds']:.2f} s wall"
          f" ({s['real_time_factor']:.1f}x real time), {len(result['events'])} events", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
