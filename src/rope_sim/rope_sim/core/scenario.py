"""Scenario files: a level, parameters, a start state and a timeline of inputs.

The format is public (README, "Scenario format"). ``load_scenario`` validates
everything before anything runs and raises ScenarioError naming the file and
the field; ``run`` drives a World through the timeline deterministically: the
same file gives bit-identical samples and events.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Iterable

from .level import LevelError, load_level
from .params import SPECS, ParamError, core_defaults, validate_updates
from .ropes import warm_up
from .world import World

TOP_KEYS = {"description", "level", "duration", "params", "avatar_start", "rope_at_start", "inputs", "sample_rate"}
INPUT_KEYS = {"t", "move", "jump", "fire", "release", "set"}
MAX_DURATION = 3600.0  # s of simulated time: a guard against typos like 1e9


class ScenarioError(ValueError):
    def __init__(self, path: str, fieldname: str, problem: str):
        where = f"field '{fieldname}': " if fieldname else ""
        super().__init__(f"{path}: {where}{problem}")
        self.path, self.field, self.problem = path, fieldname, problem


@dataclass(frozen=True)
class InputEntry:
    t: float
    move: tuple[int, int] = (0, 0)
    jump: bool = False
    fire: bool = False
    release: bool = False
    set: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d: dict[str, Any] = {"t": self.t, "move": list(self.move)}
        if self.jump:
            d["jump"] = True
        if self.fire:
            d["fire"] = True
        if self.release:
            d["release"] = True
        if self.set:
            d["set"] = dict(self.set)
        return d


@dataclass(frozen=True)
class Scenario:
    path: str
    level_path: str
    duration: float
    params: dict
    inputs: tuple[InputEntry, ...] = ()
    avatar_start: tuple[float, float] | None = None
    rope_anchor: tuple[float, float] | None = None
    sample_rate: float = 60.0
    description: str = ""


def _number(path, name, value, lo=None, hi=None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(path, name, f"expected a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the float range
        raise ScenarioError(path, name, "must be finite, got an integer beyond the float range") from None
    if not math.isfinite(value):
        raise ScenarioError(path, name, f"must be finite, got {value}")
    if lo is not None and value < lo:
        raise ScenarioError(path, name, f"{value:g} is below the minimum {lo:g}")
    if hi is not None and value > hi:
        raise ScenarioError(path, name, f"{value:g} is above the maximum {hi:g}")
    return value


def _point(path, name, value) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(path, name, f"expected [x, y] in metres, got {value!r}")
    return (_number(path, f"{name}[0]", value[0], -1e6, 1e6), _number(path, f"{name}[1]", value[1], -1e6, 1e6))


def _bool(path, name, value) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(path, name, f"expected true or false, got {value!r}")
    return value


def _params(path, name, value) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(path, name, f"expected a mapping of parameter names to values, got {value!r}")
    for key in value:
        spec = SPECS.get(key) if isinstance(key, str) else None
        if spec is None:
            raise ScenarioError(path, f"{name}.{key}", "unknown parameter")
        if spec.scope != "core":
            raise ScenarioError(path, f"{name}.{key}", "a ROS node setting, not a simulation parameter")
    return dict(value)


def _level_file(scenario_path: str, level: str) -> str:
    """The scenario's level (rope_sim.paths.find_level: relative to the scenario file, or a name
    in levels/); ScenarioError naming the field when there is none."""
    from ..paths import find_level

    try:
        return str(find_level(level, relative_to=os.path.dirname(os.path.abspath(scenario_path))))
    except (FileNotFoundError, OSError) as e:
        raise ScenarioError(scenario_path, "level", str(e)) from None


def parse_scenario(data: Any, path: str) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(path, "", "a scenario is a YAML mapping")
    for key in data:
        if key not in TOP_KEYS:
            raise ScenarioError(path, str(key), f"unknown key (known: {', '.join(sorted(TOP_KEYS))})")
    for key in ("level", "duration"):
        if key not in data:
            raise ScenarioError(path, key, "required")
    if not isinstance(data["level"], str) or not data["level"]:
        raise ScenarioError(path, "level", f"expected a file path, got {data['level']!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(path, "description", "expected text")
    duration = _number(path, "duration", data["duration"], 0.0, MAX_DURATION)
    sample_rate = _number(path, "sample_rate", data.get("sample_rate", 60), 0.1, 1000.0)
    params = _params(path, "params", data.get("params", {}) or {})
    try:
        merged = validate_updates(core_defaults(), params)
    except ParamError as e:
        raise ScenarioError(path, f"params.{e.name}", e.reason) from None
    avatar_start = _point(path, "avatar_start", data["avatar_start"]) if data.get("avatar_start") is not None else None
    anchor = None
    if data.get("rope_at_start") is not None:
        r = data["rope_at_start"]
        if not isinstance(r, dict) or set(r) != {"anchor"}:
            raise ScenarioError(path, "rope_at_start", "expected {anchor: [x, y]}")
        anchor = _point(path, "rope_at_start.anchor", r["anchor"])
    inputs = []
    raw = data.get("inputs", []) or []
    if not isinstance(raw, list):
        raise ScenarioError(path, "inputs", "expected a list of entries")
    last_t = -math.inf
    for i, entry in enumerate(raw):
        name = f"inputs[{i}]"
        if not isinstance(entry, dict):
            raise ScenarioError(path, name, f"expected a mapping, got {entry!r}")
        for key in entry:
            if key not in INPUT_KEYS:
                raise ScenarioError(path, f"{name}.{key}", f"unknown key (known: {', '.join(sorted(INPUT_KEYS))})")
        if "t" not in entry:
            raise ScenarioError(path, f"{name}.t", "required")
        t = _number(path, f"{name}.t", entry["t"], 0.0, MAX_DURATION)
        if t < last_t:
            raise ScenarioError(path, f"{name}.t", f"times must not decrease ({t:g} after {last_t:g})")
        last_t = t
        move = entry.get("move", [0, 0])
        if (not isinstance(move, (list, tuple)) or len(move) != 2
                or any(isinstance(m, bool) or m not in (-1, 0, 1) for m in move)):
            raise ScenarioError(path, f"{name}.move", f"expected [x, y] with each of -1, 0, 1; got {move!r}")
        changes = _params(path, f"{name}.set", entry.get("set", {}) or {})
        try:
            merged = validate_updates(merged, changes)
        except ParamError as e:
            raise ScenarioError(path, f"{name}.set.{e.name}", e.reason) from None
        inputs.append(InputEntry(t, (int(move[0]), int(move[1])),
                                 _bool(path, f"{name}.jump", entry.get("jump", False)),
                                 _bool(path, f"{name}.fire", entry.get("fire", False)),
                                 _bool(path, f"{name}.release", entry.get("release", False)), changes))
    return Scenario(path=path, level_path=_level_file(path, data["level"]), duration=duration,
                    params=params, inputs=tuple(inputs), avatar_start=avatar_start, rope_anchor=anchor,
                    sample_rate=sample_rate, description=description)


def load_scenario(path: str) -> Scenario:
    import yaml

    try:
        with open(path, "rb") as f:
            text = f.read().decode("utf-8")
    except OSError as e:
        raise ScenarioError(path, "", f"cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError(path, "", "not UTF-8 text") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(path, "", f"not valid YAML{where}: {getattr(e, 'problem', e)}") from None
    return parse_scenario(data, path)


class Observer:
    """Receives the run as it happens (the Rerun logger is one)."""

    def on_start(self, world: World, scenario: Scenario) -> None: ...

    def on_step(self, world: World, events: list[dict]) -> None: ...

    def on_end(self, world: World) -> None: ...


def build_world(scn: Scenario) -> World:
    try:
        level = load_level(scn.level_path)
    except LevelError as e:
        raise ScenarioError(scn.path, "level", str(e)) from None
    try:
        world = World(level, scn.params, scn.avatar_start)
    except LevelError as e:  # level objects are checked when the world builds them
        raise ScenarioError(scn.path, "level", str(e)) from None
    if scn.rope_anchor is not None:
        res = world.attach(scn.rope_anchor)
        if not res.ok:
            raise ScenarioError(scn.path, "rope_at_start.anchor", res.reason)
    return world


def run(scn: Scenario, observers: Iterable[Observer] = ()) -> dict:
    """Run a scenario; return the result (params, samples, events, summary)."""
    observers = list(observers)
    world = build_world(scn)
    params = dict(world.params)
    # compile or load the kernels of every rope type the scenario can fire before the clock starts
    sets = [params] + [e.set for e in scn.inputs if e.set]
    kinds = {s["rope.type"] for s in sets if "rope.type" in s}
    warm_up(*sorted(kinds), explicit=any(s.get("rope.spring_method") == "explicit" for s in sets))
    wall0 = time.perf_counter()
    for ob in observers:
        ob.on_start(world, scn)
    events = world.pop_events()
    for ob in observers:
        ob.on_step(world, events)
    samples = [world.sample()]
    pending = list(scn.inputs)
    sample_dt = 1.0 / scn.sample_rate
    next_sample = sample_dt
    eps = 1e-9
    while world.t < scn.duration - eps:
        while pending and pending[0].t <= world.t + eps:
            entry = pending.pop(0)
            if entry.set:
                world.set_params(entry.set)
            world.set_input(entry.move[0], entry.move[1], entry.jump)
            if entry.release:
                world.release()
            if entry.fire:
                world.fire()
        world.step()
        new = world.pop_events()
        events.extend(new)
        for ob in observers:
            ob.on_step(world, new)
        if world.t >= next_sample - eps:
            samples.append(world.sample())
            while next_sample <= world.t + eps:
                next_sample += sample_dt
    for ob in observers:
        ob.on_end(world)
    wall = time.perf_counter() - wall0
    return {
        "scenario": os.path.abspath(scn.path),
        "level": os.path.abspath(scn.level_path),
        "params": params,
        "samples": samples,
        "events": events,
        "summary": {"steps": world.steps, "sim_seconds": world.t, "wall_seconds": wall,
                    "real_time_factor": world.t / wall if wall > 0 else None,
                    "counts": world.counts(), "baseline_counts": world.baseline_counts},
    }
