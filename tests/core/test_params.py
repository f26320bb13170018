"""The parameter table: one source of truth for ROS parameters, scenarios and the docs (docs/parameters.md,
checked in test_docs.py). Its validation rules are tested in test_param_validation.py."""
from __future__ import annotations

import math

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


def test_table_renders_every_row():
    table = P.markdown_table()
    for spec in P.PARAMS:
        assert f"`{spec.name}`" in table
    assert "10 … 1000" in table  # physics.rate range


def test_every_float_range_is_finite():
    for spec in P.PARAMS:
        if spec.type is float:
            assert math.isfinite(spec.min) and math.isfinite(spec.max)
