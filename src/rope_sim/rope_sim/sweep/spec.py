"""Sweep specs: a base scenario, a grid of parameter values, fixed overrides, zipped axes, repeats.

``load_spec(path)`` checks everything before any run starts and raises SpecError naming the
spec file and the field. Each run's scenario is checked by the scenario runner's own parser
(``core.scenario.parse_scenario``), so a sweep accepts exactly what a scenario file accepts.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
from dataclasses import dataclass
from typing import Any

from ..core.params import ParamError, check_value
from ..core.scenario import ScenarioError, _params, load_scenario, parse_scenario
from .ident import code_version, run_id, sha256_file

SPEC_KEYS = {"description", "scenario", "set", "grid", "zip", "repeats", "duration", "time_limit", "record"}
MAX_RUNS = 1_000_000  # a guard against a typo turning a grid into billions of runs


class SpecError(ScenarioError):
    """A bad sweep spec: the file and the field named, as the scenario runner names them."""


@dataclass(frozen=True)
class Run:
    index: int
    id: str
    values: dict  # the grid and zip axes' values of this run
    repeat: int
    data: dict  # the run's scenario mapping, as a scenario file would hold it


@dataclass(frozen=True)
class Sweep:
    path: str
    scenario_path: str
    level_path: str
    description: str
    axes: tuple  # names of the varied parameters, in spec order
    runs: tuple
    time_limit: float | None
    record: bool
    code: str  # the code version in every run id

    def task(self, run: Run) -> dict:
        """What a worker needs for one run (it may not share this machine's files)."""
        with open(self.level_path, "rb") as f:
            level = f.read()
        return {"id": run.id, "data": run.data, "scenario_path": self.scenario_path,
                "level_path": self.level_path, "level_bytes": level, "record": self.record}


def _yaml_loader():
    """PyYAML's safe loader, also reading 1e3 and 2E-4 as floats (YAML 1.1 needs a dot)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
        list("-+0123456789."))
    return Loader


def read_yaml(path: str, error=SpecError) -> Any:
    import yaml

    try:
        with open(path, "rb") as f:
            text = f.read().decode("utf-8")
    except OSError as e:
        raise error(path, "", f"cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise error(path, "", "not UTF-8 text") from None
    try:
        return yaml.load(text, Loader=_yaml_loader())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(path, "", f"not valid YAML{where}: {getattr(e, 'problem', e)}") from None


def find_scenario(spec_path: str, name: str) -> str:
    """A scenario path relative to the spec's folder, absolute, or a name in scenarios/."""
    base = os.path.dirname(os.path.abspath(spec_path))
    candidate = name if os.path.isabs(name) else os.path.join(base, name)
    if os.path.isfile(candidate):
        return os.path.normpath(candidate)
    if os.sep not in name and "/" not in name:
        try:
            from ..paths import repo_or_share_dir

            folder = repo_or_share_dir("scenarios")
            for n in (name, name + ".yaml"):
                if (folder / n).is_file():
                    return str(folder / n)
        except FileNotFoundError:
            pass
    raise SpecError(spec_path, "scenario", f"no scenario {name!r} (a path relative to the spec, or a name in "
                                           f"scenarios/)")


def _axes(path: str, data: dict) -> tuple[list[tuple[str, list]], list[list[tuple[str, list]]]]:
    grid = data.get("grid")
    zips = data.get("zip") or []
    if grid is None and not zips:
        raise SpecError(path, "grid", "required: a mapping of parameter name -> list of values")
    if grid is not None and not isinstance(grid, dict):
        raise SpecError(path, "grid", f"expected a mapping of parameter name -> list of values, got {grid!r}")
    grid = grid or {}
    if not grid and not zips:
        raise SpecError(path, "grid", "empty grid: no parameter to vary")
    axes = []
    for name, values in grid.items():
        if not isinstance(values, list):
            raise SpecError(path, f"grid.{name}", f"expected a list of values, got {values!r}")
        if not values:
            raise SpecError(path, f"grid.{name}", "empty list of values")
        axes.append((str(name), values))
    if isinstance(zips, dict):
        zips = [zips]
    if not isinstance(zips, list):
        raise SpecError(path, "zip", "expected a mapping (or a list of mappings) of parameter -> list of values")
    groups = []
    for g, group in enumerate(zips):
        where = "zip" if len(zips) == 1 else f"zip[{g}]"
        if not isinstance(group, dict) or not group:
            raise SpecError(path, where, f"expected a non-empty mapping of parameter -> list of values, got {group!r}")
        lengths = set()
        for name, values in group.items():
            if not isinstance(values, list) or not values:
                raise SpecError(path, f"{where}.{name}", f"expected a non-empty list of values, got {values!r}")
            lengths.add(len(values))
        if len(lengths) != 1:
            raise SpecError(path, where, f"zipped lists must have one length, got {sorted(lengths)}")
        groups.append([(str(n), v) for n, v in group.items()])
    names = [n for n, _ in axes] + [n for grp in groups for n, _ in grp]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SpecError(path, dup[0], "varied twice (in grid and zip, or in two zip groups)")
    return axes, groups


def _check(spec_path: str, base: dict, scenario_path: str, params: dict, fieldname: str) -> None:
    """The scenario runner's checks on base + params; errors renamed to the spec's field."""
    try:
        parse_scenario({**base, "params": params}, scenario_path)
    except ScenarioError as e:
        if e.field.startswith("params."):
            raise SpecError(spec_path, fieldname.format(name=e.field[len("params."):]), e.problem) from None
        raise SpecError(spec_path, fieldname.format(name=e.field), f"{e.problem} (in {e.path})") from None


def _check_axis(spec_path: str, where: str, name: str, values: list, indexed: bool = True) -> None:
    """An axis's name and each of its values on their own (the parameter table's checks); the
    combinations are checked by the scenario parser once the grid is expanded."""
    try:
        _params(spec_path, "params", {name: values[0]})
    except ScenarioError as e:
        raise SpecError(spec_path, f"{where}.{name}", e.problem) from None
    for i, v in enumerate(values):
        try:
            check_value(name, v)
        except ParamError as e:
            raise SpecError(spec_path, f"{where}.{name}" + (f"[{i}]" if indexed else ""), e.reason) from None


def load_spec(path: str) -> Sweep:
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise SpecError(path, "", "a sweep spec is a YAML mapping")
    for key in data:
        if key not in SPEC_KEYS:
            raise SpecError(path, str(key), f"unknown key (known: {', '.join(sorted(SPEC_KEYS))})")
    if not isinstance(data.get("scenario"), str) or not data["scenario"]:
        raise SpecError(path, "scenario", "required: a scenario file (relative to the spec) or a name in scenarios/")
    scenario_path = find_scenario(path, data["scenario"])
    try:  # the scenario as the scenario runner reads it (plain YAML)
        scn = load_scenario(scenario_path)
    except ScenarioError as e:
        raise SpecError(path, "scenario", str(e)) from None
    import yaml

    with open(scenario_path, "rb") as f:
        base = dict(yaml.safe_load(f.read().decode("utf-8")))
    base["level"] = str(scn.level_path)  # absolute: the run's scenario may be parsed anywhere
    if "duration" in data:
        base["duration"] = data["duration"]
        _check(path, base, scenario_path, dict(scn.params), "duration")
    fixed = data.get("set") or {}
    if not isinstance(fixed, dict):
        raise SpecError(path, "set", f"expected a mapping of parameter name -> value, got {fixed!r}")
    for name, value in fixed.items():
        _check_axis(path, "set", str(name), [value], indexed=False)
    params0 = {**scn.params, **fixed}
    axes, groups = _axes(path, data)
    for name, values in axes:
        _check_axis(path, "grid", name, values)
    for g, group in enumerate(groups):
        for name, values in group:
            _check_axis(path, "zip" if len(groups) == 1 else f"zip[{g}]", name, values)
    repeats = data.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise SpecError(path, "repeats", f"expected a whole number >= 1, got {repeats!r}")
    time_limit = data.get("time_limit")
    if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(time_limit, (int, float))
                                   or not time_limit > 0):
        raise SpecError(path, "time_limit", f"expected seconds > 0, got {time_limit!r}")
    record = data.get("record", False)
    if not isinstance(record, bool):
        raise SpecError(path, "record", f"expected true or false, got {record!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SpecError(path, "description", "expected text")
    total = repeats
    for _, v in axes:
        total *= len(v)
    for grp in groups:
        total *= len(grp[0][1])
    if total > MAX_RUNS:
        raise SpecError(path, "grid", f"{total} runs is above the limit of {MAX_RUNS}")
    code = code_version(record)
    runs = _expand(path, base, scenario_path, params0, axes, groups, repeats, code, record)
    return Sweep(path=os.path.abspath(path), scenario_path=scenario_path, level_path=str(scn.level_path),
                 description=description, axes=tuple(n for n, _ in axes) + tuple(n for g in groups for n, _ in g),
                 runs=tuple(runs), time_limit=float(time_limit) if time_limit else None, record=record, code=code)


def _expand(path, base, scenario_path, params0, axes, groups, repeats, code, record) -> list[Run]:
    dims = [[[(n, v)] for n, v in zip([name] * len(values), values)] for name, values in axes]
    for grp in groups:
        dims.append([[(n, vals[k]) for n, vals in grp] for k in range(len(grp[0][1]))])
    scenario_sha = sha256_file(scenario_path)
    level_sha = sha256_file(base["level"])
    runs = []
    for combo in itertools.product(*dims):
        values = dict(kv for part in combo for kv in part)
        params = {**params0, **values}
        data = {**base, "params": params}
        # a combination can break a cross-parameter rule that no single value breaks
        try:
            parse_scenario(data, scenario_path)
        except ScenarioError as e:
            raise SpecError(path, "grid", f"the run {json.dumps(values)}: {e.field}: {e.problem}") from None
        for r in range(repeats):
            # the level by its contents, not its path: a moved checkout keeps its runs
            rid = run_id({"scenario": {**data, "level": os.path.basename(base["level"])},
                          "scenario_sha": scenario_sha, "level_sha": level_sha, "code": code, "repeat": r,
                          "record": record})
            runs.append(Run(index=len(runs), id=rid, values=values, repeat=r, data=data))
    return runs


def spec_digest(sweep: Sweep) -> str:
    return hashlib.sha256("".join(r.id for r in sweep.runs).encode()).hexdigest()[:16]
