"""Re-simulate a recording, or a what-if of it: ``python -m rope_sim.replay FILE.rrd --out NEW.rrd``.

    python -m rope_sim.replay FILE.rrd [--set NAME=VALUE ...] --out NEW.rrd [--json OUT.json]
                              [--recording NAME|INDEX|ID]

Reads the recording's static ``/meta`` (level, initial parameters, avatar start) and the
per-step ``/inputs`` (the commands each step ran with), rebuilds the World and applies the same
commands step by step. Without ``--set`` the new trajectory is the recorded one, bit for bit.
With ``--set`` (e.g. ``--set rope.type=rigid``) it is a what-if: the named parameters start at
the new values and keep them (recorded changes of the same parameters are skipped), and the
recorded run is drawn faintly under ``/world/original`` in the new recording, with the distance
between the two avatars as ``/metrics/whatif/divergence``.

Exit status: 0 on success; 2 on a bad argument, an invalid ``--set`` (unknown parameter, wrong
type, out of range) or a recording that cannot be read or lacks ``/meta``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass, field
from typing import Any

from .tools.files import write_json_atomic

__all__ = ["Recorded", "ReplayError", "read_recording", "parse_set", "replay", "main"]


class ReplayError(ValueError):
    """The recording or the arguments cannot be replayed; the message says why."""


@dataclass
class Recorded:
    path: str
    name: str
    recording_id: str
    meta: dict
    inputs: dict[int, dict] = field(default_factory=dict)  # step -> World.last_commands
    positions: dict[int, tuple[float, float]] = field(default_factory=dict)  # step -> avatar (x, y)
    ropes: dict[int, list] = field(default_factory=dict)  # step -> rope points
    recordings: list[str] = field(default_factory=list)  # names of every recording in the file

    @property
    def steps(self) -> list[int]:
        return sorted(self.inputs)


# --- reading -------------------------------------------------------------------------------------
def _col(batch, name):
    i = batch.schema.get_field_index(name)
    return None if i < 0 else batch.column(i)


def _recording_names(reader, entries) -> list[str]:
    names = []
    for e in entries:
        name = ""
        for ch in reader.stream(store=e):
            if ch.entity_path == "/__properties":
                col = _col(ch.to_record_batch(), "RecordingInfo:name")
                if col is not None:
                    vals = [v for v in col.to_pylist() if v]
                    if vals:
                        name = vals[-1][0] if isinstance(vals[-1], list) else vals[-1]
                        break
        names.append(name)
    return names


def read_recording(path: str, recording: str | None = None) -> Recorded:
    """Read ``/meta``, ``/inputs`` and the avatar/rope trajectory of one recording in an .rrd."""
    from rerun.chunk import RrdReader

    if not os.path.isfile(path):
        raise ReplayError(f"{path}: no such file")
    try:
        reader = RrdReader(path)
        entries = reader.recordings()
    except Exception as e:  # noqa: BLE001 - the bindings raise RuntimeError/ValueError for bad files
        raise ReplayError(f"{path}: not a readable Rerun recording ({e})") from None
    if not entries:
        raise ReplayError(f"{path}: holds no recording")
    names = _recording_names(reader, entries)
    index = 0
    if recording is not None:
        matches = [i for i, (e, n) in enumerate(zip(entries, names)) if recording in (n, e.recording_id)]
        if not matches and recording.isdigit() and int(recording) < len(entries):
            matches = [int(recording)]
        if not matches:
            raise ReplayError(f"{path}: no recording {recording!r} (found: {', '.join(names) or 'unnamed'})")
        index = matches[0]
    entry = entries[index]
    rec = Recorded(path=path, name=names[index], recording_id=entry.recording_id, meta={}, recordings=names)
    xs: dict[int, float] = {}
    ys: dict[int, float] = {}
    for ch in reader.stream(store=entry):
        ep = ch.entity_path
        if ep not in ("/meta", "/inputs", "/metrics/avatar/position/x", "/metrics/avatar/position/y",
                      "/world/rope/line"):
            continue
        batch = ch.to_record_batch()
        if ep == "/meta":
            col = _col(batch, "TextDocument:text")
            if col is not None:
                rec.meta = json.loads(col.to_pylist()[-1][0])
            continue
        steps_col = _col(batch, "step")
        if steps_col is None:
            continue
        steps = steps_col.to_pylist()
        if ep == "/inputs":
            col = _col(batch, "TextDocument:text")
            for s, v in zip(steps, col.to_pylist()):
                if v:
                    rec.inputs[s] = json.loads(v[0])
        elif ep.startswith("/metrics/avatar/position/"):
            col = _col(batch, "Scalars:scalars")
            target = xs if ep.endswith("/x") else ys
            for s, v in zip(steps, col.to_pylist()):
                if v:
                    target[s] = v[0]
        else:
            col = _col(batch, "LineStrips2D:strips")
            if col is not None:
                for s, v in zip(steps, col.to_pylist()):
                    if v:
                        rec.ropes[s] = v[0]
    if not rec.meta:
        raise ReplayError(f"{path}: recording {rec.name or entry.recording_id} has no /meta "
                          "(not written by rope_sim's RerunObserver?)")
    rec.positions = {s: (xs[s], ys[s]) for s in xs if s in ys}
    return rec


# --- arguments -----------------------------------------------------------------------------------
def parse_set(items: list[str]) -> dict[str, Any]:
    """``NAME=VALUE`` strings -> {name: value}, typed and checked against the parameter table."""
    from .core.params import SPECS, ParamError, check_value

    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name:
            raise ReplayError(f"--set {item!r}: expected NAME=VALUE")
        spec = SPECS.get(name)
        if spec is None:
            raise ReplayError(f"--set {item!r}: unknown parameter '{name}'")
        if spec.scope != "core":
            raise ReplayError(f"--set {item!r}: '{name}' is a ROS node setting, not a simulation parameter")
        value: Any = text
        try:
            if spec.type is float:
                value = float(text)
            elif spec.type is int:
                f = float(text)
                value = int(f) if f.is_integer() else f
            elif spec.type is bool:
                low = text.lower()
                if low not in ("true", "false", "1", "0", "yes", "no"):
                    raise ReplayError(f"--set {item!r}: '{name}' expects true or false")
                value = low in ("true", "1", "yes")
        except ValueError:
            raise ReplayError(f"--set {item!r}: '{name}' expects a {spec.type.__name__}, got {text!r}") from None
        try:
            out[name] = check_value(name, value)
        except ParamError as e:
            raise ReplayError(f"--set {item!r}: {e.reason}") from None
    return out


# --- re-simulation -------------------------------------------------------------------------------
@dataclass
class _Source:
    """What RerunObserver.on_start reads from a scenario."""

    path: str | None
    description: str
    rope_anchor: tuple | None


def _find_level(meta: dict, source: str) -> str:
    """The recorded level file; if it moved, the shipped level of the same file name."""
    from .paths import find_level

    path = meta.get("level") or ""
    for candidate in (path, os.path.basename(path) or "default.tmx"):
        try:
            return str(find_level(candidate))
        except FileNotFoundError:
            continue
    raise ReplayError(f"{source}: the recorded level {path!r} no longer exists")


def replay(rec: Recorded, overrides: dict[str, Any] | None = None, out: str | None = None,
           collect_samples: bool = True) -> dict:
    """Re-simulate ``rec`` (with ``overrides``), record it to ``out``; return the result dict."""
    from .core.level import LevelError, load_level
    from .core.params import ParamError, validate_updates
    from .core.world import World

    overrides = dict(overrides or {})
    meta = rec.meta
    level_path = _find_level(meta, rec.path)
    try:
        level = load_level(level_path)
    except LevelError as e:
        raise ReplayError(str(e)) from None
    try:
        params = validate_updates(meta["params"], overrides)
    except ParamError as e:
        raise ReplayError(f"--set: {e}") from None
    except KeyError:
        raise ReplayError(f"{rec.path}: /meta lacks the initial params") from None
    start = meta.get("avatar_start")
    world = World(level, params, tuple(start) if start else None)
    whatif = bool(overrides)
    label = ", ".join(f"{k}={v}" for k, v in overrides.items())
    observer = None
    if out:
        from .adapters.rerun_log import RerunObserver

        name = (rec.name or "recording") + (f" what-if {label}" if whatif else " replay")
        observer = RerunObserver.to_file(out, name=name, extra_meta={
            "replay_of": os.path.abspath(rec.path), "replay_of_recording": rec.recording_id,
            "overrides": overrides})
        src = _Source(None, f"Replay of `{os.path.basename(rec.path)}`"
                            + (f" with {label} (the recorded run in grey)" if whatif else ""),
                      tuple(meta["rope_at_start"]) if meta.get("rope_at_start") else None)
        observer.on_start(world, src)
        if whatif:
            _log_original_path(observer, rec)
    events: list[dict] = []
    warnings: list[str] = []
    samples = [world.sample()] if collect_samples else []
    new_events = world.pop_events()
    events.extend(new_events)
    if observer:
        observer.on_step(world, new_events)
    positions = {0: (world.avatar.body.position.x, world.avatar.body.position.y)}
    steps = rec.steps
    if steps and steps != list(range(steps[0], steps[0] + len(steps))):
        warnings.append("the recording skips steps; those steps repeat the held input without actions")
    last = steps[-1] if steps else 0
    cmds_prev = {"move": [0.0, 0.0], "jump": False, "actions": []}
    for s in range(1, last + 1):
        cmds = rec.inputs.get(s)
        if cmds is None:
            cmds = {"move": cmds_prev["move"], "jump": cmds_prev["jump"], "actions": []}
        cmds_prev = cmds
        if overrides:
            cmds = _pin(cmds, overrides)
        try:
            world.apply_commands(cmds)
        except ParamError as e:
            warnings.append(f"step {s}: recorded parameter change rejected: {e}")
            world.set_input(*cmds["move"], cmds["jump"])
        world.step()
        new_events = world.pop_events()
        events.extend(new_events)
        p = world.avatar.body.position
        positions[s] = (p.x, p.y)
        if observer:
            if whatif:
                _log_original_step(observer, rec, world, s, (p.x, p.y))
            observer.on_step(world, new_events)
        if collect_samples:
            samples.append(world.sample())
    if observer:
        observer.on_end(world)
    return {
        "source": os.path.abspath(rec.path), "recording": rec.name, "overrides": overrides,
        "params": dict(params), "level": level_path, "steps": world.steps, "sim_seconds": world.t,
        **compare(positions, rec.positions),
        "warnings": warnings, "events": events, "samples": samples,
    }


def compare(replayed: dict[int, tuple], recorded: dict[int, tuple]) -> dict:
    """Replayed against recorded avatar positions, over the steps the recording holds.

    A recording need not hold every step (the sim node's has none for step 0, the state before
    its first step), so identical means: at least one recorded step, every recorded step
    replayed, and every one of them equal bit for bit.
    """
    common = sorted(s for s in recorded if s in replayed)
    diverged = [s for s in common if replayed[s] != recorded[s]]
    missing = sorted(s for s in recorded if s not in replayed)
    return {
        "identical": bool(common) and not diverged and not missing,
        "compared_steps": len(common),
        "first_divergent_step": diverged[0] if diverged else None,
        "unreplayed_steps": len(missing),
        "max_divergence": max((math.dist(replayed[s], recorded[s]) for s in common), default=0.0),
    }


def verdict(result: dict) -> str:
    """The one-line comparison ``main`` prints for a replay without ``--set``."""
    n = result["compared_steps"]
    if result["identical"]:
        return f"identical to the recording (all {n} recorded steps, bit for bit)"
    if result["first_divergent_step"] is not None:
        return (f"DIFFERS from the recording from step {result['first_divergent_step']} "
                f"(max {result['max_divergence']:.3g} m over {n} recorded steps)")
    if result["unreplayed_steps"]:
        return (f"DIFFERS from the recording: {result['unreplayed_steps']} recorded steps lie "
                f"beyond the recorded inputs and were not replayed")
    return "not compared: the recording holds no avatar positions"


def _pin(cmds: dict, overrides: dict) -> dict:
    """Drop recorded changes of the parameters a what-if pins."""
    actions = []
    for a in cmds.get("actions", []):
        if a and a[0] == "set":
            rest = {k: v for k, v in a[1].items() if k not in overrides}
            if rest:
                actions.append(["set", rest])
        else:
            actions.append(a)
    return {**cmds, "actions": actions}


def _log_original_path(observer, rec: Recorded) -> None:
    import rerun as rr

    from .adapters.rerun_log import DRAW_ORDER, ORIGINAL_COLOR

    pts = [rec.positions[s] for s in sorted(rec.positions)]
    if len(pts) >= 2:
        observer.rec.log("/world/original/path", rr.LineStrips2D([pts], colors=ORIGINAL_COLOR, radii=0.04,
                                                                 draw_order=DRAW_ORDER["original"]), static=True)
    observer.rec.log("/metrics/whatif/divergence",
                     rr.SeriesLines(names="distance to the recorded avatar (m)", colors=(90, 90, 90)), static=True)


def _log_original_step(observer, rec: Recorded, world, step: int, pos) -> None:
    import rerun as rr

    from .adapters.rerun_log import DRAW_ORDER, ORIGINAL_COLOR

    r = observer.rec
    r.set_time("step", sequence=step)
    r.set_time("sim_time", duration=world.t)
    orig = rec.positions.get(step)
    if orig is not None:
        half = 0.5 * float(world.avatar.size)
        r.log("/world/original/avatar", rr.Boxes2D(centers=[orig], half_sizes=[[half, half]], colors=ORIGINAL_COLOR,
                                                   radii=0.04, draw_order=DRAW_ORDER["original"]))
        observer.push_metric("whatif/divergence", step, world.t, math.dist(orig, pos))
    rope = rec.ropes.get(step)
    if rope:
        r.log("/world/original/rope", rr.LineStrips2D([rope], colors=ORIGINAL_COLOR, radii=0.04,
                                                      draw_order=DRAW_ORDER["original"]))
    elif step - 1 in rec.ropes:
        r.log("/world/original/rope", rr.Clear(recursive=False))


# --- command line --------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    ap.add_argument("recording", help="an .rrd written by rope_sim (scenario --rrd, the demo, the sim node)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="what-if: start with this parameter value (repeatable), e.g. rope.type=rigid")
    ap.add_argument("--out", required=True, help="write the re-simulated recording here (.rrd)")
    ap.add_argument("--json", help="also write the samples, events and comparison here")
    ap.add_argument("--recording", dest="which", help="which recording of a file holding several "
                    "(name, index or recording id); default: the first")
    args = ap.parse_args(argv)
    try:
        overrides = parse_set(args.set)
        rec = read_recording(args.recording, args.which)
        if len(rec.recordings) > 1 and args.which is None:
            print(f"replay: {args.recording} holds {len(rec.recordings)} recordings "
                  f"({', '.join(rec.recordings)}); replaying the first (choose with --recording)", file=sys.stderr)
        result = replay(rec, overrides, args.out, collect_samples=bool(args.json))
    except (ReplayError, OSError) as e:
        print(f"replay: error: {e}", file=sys.stderr)
        return 2
    if args.json:
        try:
            write_json_atomic(args.json, result)
        except OSError as e:
            print(f"replay: error: cannot write {args.json}: {e.strerror}", file=sys.stderr)
            return 2
    for w in result["warnings"]:
        print(f"replay: warning: {w}", file=sys.stderr)
    if overrides:
        line = (f"what-if {', '.join(f'{k}={v}' for k, v in overrides.items())}: "
                   f"max distance to the recorded avatar {result['max_divergence']:.3f} m")
    else:
        line = verdict(result)
    print(f"replay: {result['steps']} steps of {rec.name or os.path.basename(args.recording)}: {line}; "
          f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
