"""Rope models behind one interface (base.Rope): spring, rigid and straight."""
from .base import Anchor, Rope, RopeContext
from .chain import RigidRope, SpringRope
from .straight import StraightRope
from .warm import warm_up

ROPE_TYPES = {"spring": SpringRope, "rigid": RigidRope, "straight": StraightRope}

__all__ = ["Anchor", "Rope", "RopeContext", "ROPE_TYPES", "SpringRope", "RigidRope", "StraightRope", "warm_up"]
