"""The parameter table: one source of truth for ROS parameters, scenarios and the docs (docs/parameters.md,
checked in test_docs.py)."""
from __future__ import annotations

import math

import pytest

from rope_sim.core import params as P

ISSUE_NAMES = ["gravity", "avatar.mass", "avatar.move_speed", "avatar.jump_speed", "rope.type",
               "rope.segment_length", "rope.min_length", "rope.max_length", "rope.mass", "rope.stiffness",
               "rope.damping", "rope.reel_speed", "physics.rate", "physics.substeps", "physics.iterations"]


def test_the_issue_names_exist_with_units_and_ranges():
    for name in ISSUE_NAMES:
        spec = P.SPECS[name]
        assert spec.description
        assert spec.applies in ("live", "next_rope", "reset")
        if spec.type in (int, float):
            assert spec.min is not None and spec.max is not None and spec.min <= spec.default <= spec.max
            assert spec.unit
    assert P.SPECS["rope.type"].choices == ("spring", "rigid", "straight")
    assert P.SPECS["rope.type"].default == "spring"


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


def test_table_renders_every_row():
    table = P.markdown_table()
    for spec in P.PARAMS:
        assert f"`{spec.name}`" in table
    assert "10 … 1000" in table  # physics.rate range


def test_every_float_range_is_finite():
    for spec in P.PARAMS:
        if spec.type is float:
            assert math.isfinite(spec.min) and math.isfinite(spec.max)
