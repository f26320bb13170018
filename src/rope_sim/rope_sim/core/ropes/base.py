"""The interface every rope model implements, and what the world hands it.

A rope lives between an anchor (a point fixed to a body: the level's static
body, or a moving one) and the avatar's centre. The world calls, per substep:
``pre_substep(h)`` before ``space.step(h)`` (explicit forces) and
``post_substep(h)`` after it (constraint projection, wrapping). Reeling changes
the rest length over the next frame's substeps (Rope.set_rest_length). ``remove()`` takes every body, shape and
constraint the rope added back out of the space.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Mapping

import numpy as np
import pymunk

if TYPE_CHECKING:  # (objects.py imports this module: the names are for readers and type checkers)
    from ..corners import CornerIndex
    from ..objects import LevelObjects
    from .contact import BlockSet

# Collision categories (pymunk ShapeFilter bits).
CAT_LEVEL = 0b0001
CAT_AVATAR = 0b0010
CAT_ROPE = 0b0100
CAT_OBJECT = 0b1000
# Rope points touch blocks and level objects, never the avatar or each other.
ROPE_FILTER = pymunk.ShapeFilter(group=1, categories=CAT_ROPE, mask=CAT_LEVEL | CAT_OBJECT)
# What a fired ray (and a wrapping rope) can attach to.
SOLID_MASK = CAT_LEVEL | CAT_OBJECT


@dataclass
class Anchor:
    """A point fixed to a body, given in the body's local frame."""

    body: pymunk.Body
    local: tuple[float, float]
    # where a point on a static body is: the level's static body never moves, so pymunk is
    # asked once (the straight rope asks for its fixed points several times a substep)
    _fixed: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)
    _xy: tuple[float, float] | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.body.body_type == pymunk.Body.STATIC:
            self._fixed = self._ask_pymunk()
            self._xy = (float(self._fixed[0]), float(self._fixed[1]))

    @staticmethod
    def at(body: pymunk.Body, world_point) -> "Anchor":
        p = body.world_to_local(tuple(map(float, world_point)))
        return Anchor(body, (p.x, p.y))

    def world(self) -> np.ndarray:
        if self._fixed is not None:
            return self._fixed.copy()
        return self._ask_pymunk()

    def xy(self) -> tuple[float, float]:
        """``world()`` as two floats (no array: the straight rope's substep works on floats)."""
        if self._xy is not None:
            return self._xy
        p = self.body.local_to_world(self.local)
        return (p.x, p.y)

    def _ask_pymunk(self) -> np.ndarray:
        p = self.body.local_to_world(self.local)
        return np.array((p.x, p.y))

    def velocity(self) -> np.ndarray:
        v = self.body.velocity_at_local_point(self.local)
        return np.array((v.x, v.y))

    @property
    def is_static(self) -> bool:
        return self.body.body_type == pymunk.Body.STATIC


@dataclass(frozen=True)
class RopeOptions:
    """Switches that let a test compare a fast path with the reference it replaces; the defaults
    are what the sim runs."""

    # chain: after a run of hard projections Gauss-Newton hands over to full Newton sooner
    # (False: always chain_solver.GAUSS_NEWTON_PASSES)
    adaptive_share: bool = True
    # straight: the projection from a static point as scalar kernels (False: the numpy solver's)
    pinned_fast_path: bool = True
    # straight: a substep that wraps and unwraps nothing as one kernel (False: the Python steps)
    common_kernel: bool = True
    # straight: a taut rope in the air integrated (elastic_kernels.py; False: projected every substep)
    free_flight: bool = True
    # chain: only the points near a block or an object keep a collision shape in the space
    # (shape_gate.py; False: every point's shape stays in)
    gate_shapes: bool = True


@dataclass
class RopeContext:
    """What a rope needs from the world, without depending on World itself."""

    space: pymunk.Space
    avatar: pymunk.Body
    params: Callable[[], Mapping[str, Any]]  # the current parameter values
    corners: CornerIndex | None = None  # the level's corners (straight rope), see corners.py
    blocks: BlockSet | None = None  # the level's static blocks (chain ropes' push-out)
    emit: Callable[..., None] = lambda kind, **data: None  # world event sink
    bounds: tuple[float, float, float, float] = (-1e9, -1e9, 1e9, 1e9)  # x0, y0, x1, y1
    grip: Callable[[], float] = lambda: 0.0  # N the avatar's feet hold sideways now (0: airborne)
    objects: LevelObjects | None = None  # the level's objects (the straight rope wraps their moving boxes)
    # how many shapes other than the rope's the space holds that ``blocks`` and ``objects`` stand for
    # (the level's, the objects', the avatar's); None: unknown (a chain keeps all its shapes in)
    partners: int | None = None
    options: RopeOptions = field(default_factory=RopeOptions)


class Rope(ABC):
    """Common interface of the rope models (spring, rigid, straight)."""

    kind: ClassVar[str]

    def __init__(self, ctx: RopeContext, anchor: Anchor):
        self.ctx = ctx
        self.anchor = anchor
        self.tension = 0.0  # N, at the avatar end, from the last substep
        self._reel_pending = 0.0  # rest length still to reel this frame (set_rest_length)
        self._reel_steps = 0  # substeps left to reel it over

    # --- stepping -------------------------------------------------------------
    def pre_substep(self, h: float) -> None:
        """Before space.step(h): explicit forces, if the model has any."""

    @abstractmethod
    def post_substep(self, h: float) -> None:
        """After space.step(h): project constraints, update velocities."""

    def substeps_needed(self, dt: float) -> int:
        """Substeps this rope needs in a frame of ``dt`` seconds (the world takes at least
        ``physics.substeps``). 1 unless a rope model asks for more."""
        return 1

    def pre_frame(self, dt: float) -> None:
        """Once per frame of ``dt`` seconds, after the commands and before the substeps."""

    def post_frame(self, dt: float) -> None:
        """Once per frame after the substeps (bookkeeping, events)."""

    # --- control --------------------------------------------------------------
    @property
    @abstractmethod
    def rest_length(self) -> float:
        """Total rest length from the anchor to the avatar, metres."""

    def set_rest_length(self, length: float) -> None:
        """Reel to a new total rest length (already clamped by the world) over the frame's
        substeps, an equal share in each: a frame's worth of rope in one substep would jerk the
        avatar (a tension spike of m·Δ/h² once the overshoot comes back)."""
        self._reel_pending = self._reel_amount(length)
        self._reel_steps = max(int(self.ctx.params()["physics.substeps"]), 1)

    @abstractmethod
    def _reel_amount(self, length: float) -> float:
        """How much the rope's own rest length must change to reach total ``length``, metres."""

    def _reel_share(self) -> float | None:
        """This substep's share of the pending reel, metres (None: nothing to reel)."""
        if self._reel_steps <= 0:
            return None
        d = self._reel_pending / self._reel_steps
        self._reel_pending -= d
        self._reel_steps -= 1
        if self._reel_steps == 0:
            self._reel_pending = 0.0  # the last share took it all: no rounding left over
        return d

    def apply_params(self, params: Mapping[str, Any]) -> None:
        """Live parameter changes (stiffness, damping, gravity is the space's)."""

    # --- state ----------------------------------------------------------------
    @abstractmethod
    def points(self) -> np.ndarray:
        """(k, 2) array of the rope's points from the anchor to the avatar."""

    @property
    def length(self) -> float:
        """Current geometric length along the rope, metres."""
        p = self.points()
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))

    def energy(self, gravity: float) -> float:
        """Kinetic + gravitational + elastic energy of the rope's own bodies (J)."""
        return 0.0

    def fault(self) -> str | None:
        """A reason string when the rope's state is non-finite or exploding."""
        p = self.points()
        if not np.all(np.isfinite(p)):
            return "non-finite rope state"
        x0, y0, x1, y1 = self.ctx.bounds
        if np.any(p[:, 0] < x0) or np.any(p[:, 0] > x1) or np.any(p[:, 1] < y0) or np.any(p[:, 1] > y1):
            return "rope left the level"
        return None

    @property
    def body_count(self) -> int:
        return 0

    @property
    def constraint_count(self) -> int:
        return 0

    @abstractmethod
    def remove(self) -> None:
        """Take everything this rope added out of the space."""
