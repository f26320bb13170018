"""Parameter validation, in one place: the table's rules (type, range, choices, the min/max cross
rule), all or nothing through ``World.set_params``, and a scenario's ``params`` and ``set`` naming
the field. The same rules through the ROS parameter services are tested with the running sim
(tests/ros/test_ros_sim.py, fuzz/test_fuzz.py); the table itself in test_params.py."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from param_values import GARBAGE, in_range, world_is_finite
from rope_sim.core import params as P
from rope_sim.core.level import Level, load_level
from rope_sim.core.params import ParamError
from rope_sim.core.world import World
from rope_sim.paths import find_level

REPO = Path(__file__).resolve().parents[2]
LEVEL_PATH = REPO / "levels" / "default.tmx"
LEVEL = load_level(str(find_level("default")))
CORE_SPECS = [s for s in P.PARAMS if s.scope == "core"]
FAST = settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# --- the table's rules ---------------------------------------------------------------------------

def test_defaults_pass_their_own_validation():
    for spec in P.PARAMS:
        assert P.check_value(spec.name, spec.default) == spec.default
    P.check_cross(P.defaults())


@pytest.mark.parametrize("name,value,fragment", [
    ("gravity", float("nan"), "finite"),
    ("gravity", float("inf"), "finite"),
    ("gravity", -1.0, "below the minimum"),
    ("gravity", 1e9, "above the maximum"),
    ("gravity", "9.81", "expected a number"),
    ("gravity", True, "expected a number"),
    ("physics.substeps", 2.5, "expected an integer"),
    ("physics.substeps", 0, "below the minimum"),
    ("rope.type", "elastic", "must be one of"),
    ("rope.type", 3, "expected a string"),
    ("no.such.param", 1, "unknown parameter"),
])
def test_bad_values_are_rejected_with_a_reason(name, value, fragment):
    with pytest.raises(P.ParamError) as err:
        P.check_value(name, value)
    assert fragment in err.value.reason and err.value.name == name


def test_integers_are_accepted_for_floats_and_whole_floats_for_ints():
    assert P.check_value("gravity", 3) == 3.0 and isinstance(P.check_value("gravity", 3), float)
    assert P.check_value("physics.substeps", 8.0) == 8


def test_cross_rule_min_not_above_max_all_or_nothing():
    current = P.core_defaults()
    with pytest.raises(P.ParamError) as err:
        P.validate_updates(current, {"gravity": 1.0, "rope.min_length": 20.0})
    assert "rope.max_length" in err.value.reason
    assert current == P.core_defaults()
    merged = P.validate_updates(current, {"rope.min_length": 20.0, "rope.max_length": 30.0})
    assert merged["rope.min_length"] == 20.0


# --- World.set_params: all or nothing --------------------------------------------------------------

def box_level(cols=40, rows=30, spawn=(10.0, 1.0)):
    solid = np.zeros((rows, cols), dtype=bool)
    solid[0, :] = solid[-1, :] = True
    solid[:, 0] = solid[:, -1] = True
    return Level.from_grid(solid, 0.5, spawn)


def test_rejected_parameters_change_nothing():
    world = World(box_level())
    before = dict(world.params)
    with pytest.raises(ParamError) as err:
        world.set_params({"gravity": 5.0, "rope.min_length": 50.0})  # min > max
    assert err.value.name == "rope.min_length"
    assert dict(world.params) == before
    with pytest.raises(ParamError):
        world.set_params({"gravity": float("nan")})
    with pytest.raises(ParamError):
        world.set_params({"no.such": 1})
    assert dict(world.params) == before
    assert world.set_params({"gravity": 5.0}) == ["gravity"]
    assert world.space.gravity.y == -5.0


@st.composite
def param_update(draw):
    spec = draw(st.sampled_from(CORE_SPECS))
    negated = in_range(spec).map(lambda v: v * -1 if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
    value = draw(st.one_of(in_range(spec), GARBAGE, negated))
    updates = {spec.name: value}
    if draw(st.booleans()):  # sometimes a second parameter in the same (atomic) update
        other = draw(st.sampled_from(CORE_SPECS))
        updates[other.name] = draw(st.one_of(in_range(other), GARBAGE))
    return updates


@FAST
@given(updates=param_update(), rope_type=st.sampled_from(["spring", "rigid", "straight"]))
def test_core_set_params_is_all_or_nothing_and_accepted_values_stay_finite(updates, rope_type):
    world = World(LEVEL, {"rope.type": rope_type})
    world.set_input(0.0, 1.0)
    assert world.fire().ok
    world.set_input(0.0, 0.0)
    world.step(2)
    before = dict(world.params)
    try:
        world.set_params(updates)
    except ParamError as e:
        assert dict(world.params) == before  # all or nothing
        assert e.name in updates or e.name == "rope.min_length"
        assert e.reason
        return
    # accepted: every value is of the row's type and in its range
    for name, value in updates.items():
        spec = P.SPECS[name]
        got = world.params[name]
        assert type(got) is spec.type
        if spec.min is not None:
            assert spec.min <= got <= spec.max
    # next_rope / reset parameters take effect on the next rope / respawn: exercise those too
    if any(P.SPECS[n].applies != "live" for n in updates):
        world.reset()
        world.step(5)
        world.set_input(0.0, 1.0)
        world.fire()
        world.set_input(0.0, 0.0)
    with np.errstate(all="ignore"):
        for _ in range(60):
            world.step()
            assert world_is_finite(world)
    kinds = {e["kind"] for e in world.pop_events()}
    assert "avatar_fault" not in kinds or "reset" in kinds


@FAST
@given(lo=st.floats(0.1, 100.0), hi=st.floats(0.1, 100.0), together=st.booleans())
def test_cross_rule_min_length_above_max_length_is_rejected(lo, hi, together):
    world = World(LEVEL)
    before = dict(world.params)
    if together:
        updates = {"rope.min_length": lo, "rope.max_length": hi}
    else:  # one at a time against the current other value
        updates = {"rope.min_length": lo}
        hi = before["rope.max_length"]
    if lo > hi:
        with pytest.raises(ParamError, match="rope.max_length"):
            world.set_params(updates)
        assert dict(world.params) == before
    else:
        world.set_params(updates)
        assert world.params["rope.min_length"] == lo


def test_huge_integer_parameter_is_a_param_error():
    world = World(LEVEL)
    with pytest.raises(ParamError):
        world.set_params({"gravity": 10 ** 400})


# --- a scenario's params and set: the CLI names the field and writes nothing -----------------------

BAD_SCENARIO_PARAMS = [
    ("duration: 1\nparams: {rope.typo: 1}\n", "params.rope.typo"),
    ("duration: 1\nparams: {gravity: abc}\n", "params.gravity"),
    ("duration: 1\nparams: {gravity: 1000}\n", "params.gravity"),
    ("duration: 1\nparams: {rope.type: elastic}\n", "params.rope.type"),
    ("duration: 1\nparams: {rope.min_length: 20, rope.max_length: 10}\n", "params.rope.min_length"),
    ("duration: 1\nparams: {level: other.tmx}\n", "params.level"),
    ("duration: 1\ninputs: [{t: 0, set: {gravity: -1}}]\n", "inputs[0].set.gravity"),
]


@pytest.mark.parametrize("body,field", BAD_SCENARIO_PARAMS)
def test_bad_scenario_params_name_the_field_and_write_nothing(tmp_path, body, field):
    path = tmp_path / "s.yaml"
    path.write_text(f"level: {LEVEL_PATH}\n{body}")
    out = tmp_path / "r.json"
    proc = subprocess.run([sys.executable, "-m", "rope_sim.scenario", str(path), "--out", str(out)],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2
    assert str(path) in proc.stderr and f"'{field}'" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
