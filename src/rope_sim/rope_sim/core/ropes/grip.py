"""The grip rule, one for every rope kind: the feet of an avatar standing on the ground hold the
rope's sideways pull up to their grip.

The projections move the avatar after pymunk has solved its contacts, so without the rule a
sideways pull would slide a standing avatar by w·λ every substep whatever its footing. The world
says how much the feet hold now (RopeContext.grip, N; 0 when not standing still on the ground).
"""
from __future__ import annotations

from ..jit import kernel


@kernel  # (the straight rope's grounded projection kernel calls it)
def holds_sideways(pull_x: float, grip: float) -> bool:
    """Whether the feet take a sideways pull ``pull_x``: at most ``grip``, in the same units (N,
    or N·s² when both are a projection's multiplier times h²)."""
    return abs(pull_x) <= grip


def holds(pull: complex, grip: float, weight: float) -> bool:
    """Whether the feet take the whole ``pull`` (N, x + iy) of a rope that fixes the avatar in
    place: sideways within the grip, and upwards less than the avatar's weight (more lifts it)."""
    return holds_sideways(pull.real, grip) and pull.imag < weight
