"""Hypothesis strategies for parameter values, and the finite-world check, shared by
core/test_param_validation.py (the core's all-or-nothing rule) and fuzz/test_fuzz.py (the same
values through the ROS parameter services and the input paths)."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from rope_sim.core import params as P
from rope_sim.core.world import World


def in_range(spec: P.ParamSpec):
    if spec.choices:
        return st.sampled_from(spec.choices)
    if spec.type is int:
        return st.integers(int(spec.min), int(spec.max))
    if spec.type is float:
        return st.floats(spec.min, spec.max, allow_nan=False)
    if spec.type is bool:
        return st.booleans()
    return st.text(max_size=20)


GARBAGE = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -1.0, 1e300, -1e300, 1e-300,
                     2 ** 63, -(2 ** 63), 5e-324, "", "1.0", "nan", True, False, None, [], [1.0], {}, (1, 2)]),
    st.floats(),  # includes NaN, inf, subnormals
    st.integers(-(2 ** 63), 2 ** 63),  # what YAML, JSON and ROS can carry (huge ints too)
    st.text(max_size=10),
    st.lists(st.floats(allow_nan=False), max_size=3),
)


def world_is_finite(world: World) -> bool:
    b = world.avatar.body
    vals = [b.position.x, b.position.y, b.velocity.x, b.velocity.y]
    if world.rope is not None:
        vals += list(np.asarray(world.rope.points(), float).ravel())
    return all(math.isfinite(v) for v in vals)
