"""Rope models behind one interface (base.Rope): spring, rigid and straight.

base.py          the interface, RopeContext (what the world hands a rope), RopeOptions, reeling
chain.py         the spring and rigid ropes: point masses projected by chain_solver.py
body_mirror.py   the chain's state exchange with pymunk
shape_gate.py    only the chain's points near a block or an object keep a collision shape in the space
chain_solver.py  the chain's length projection, damping and swing restoration (calls the kernels)
chain_kernels.py, shake_kernels.py, motion_kernels.py, linalg_kernels.py
                 the compiled kernels (core/jit.py): projections, SHAKE, velocities, banded solves
rest.py          a resting chain reuses its last substep
warm.py          warm_up(*kinds): compile (side by side) or load rope types' kernels before the first frame
contact.py       rope points against the level's blocks
straight.py      the straight rope's state and hooks
wrap.py          where the straight rope wraps and unwraps
projection.py    the straight rope's projections
coupling.py      rope ends on rigid bodies: effective masses and corrections
grip.py          the feet's hold on the rope, for every rope kind
"""
from .base import Anchor, Rope, RopeContext, RopeOptions
from .chain import RigidRope, SpringRope
from .straight import StraightRope
from .warm import warm_up

ROPE_TYPES = {"spring": SpringRope, "rigid": RigidRope, "straight": StraightRope}

__all__ = ["Anchor", "Rope", "RopeContext", "RopeOptions", "ROPE_TYPES", "SpringRope", "RigidRope", "StraightRope",
           "warm_up"]
