"""The avatar: a dynamic, non-rotating box moved by the arrows.

Control is velocity-based, as platformers do it: on the ground the horizontal
velocity is driven to the target within a bounded acceleration (so walking
does not depend on mass or friction); in the air or on a rope the arrows only
accelerate it, and with no arrow held the horizontal velocity is kept.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi as _ffi
from pymunk._chipmunk_cffi import lib as _cp

from .ropes.base import CAT_AVATAR, CAT_LEVEL, CAT_OBJECT

GROUND_ACCEL = 60.0  # m/s², how fast walking reaches and leaves the move speed
GRIP_SLIP_SPEED = 0.1  # m/s over the ground: faster, the feet slide (or walk) and do not hold a rope
GROUND_NORMAL_Y = 0.7  # a contact counts as ground when its normal is this close to vertical
CORNER_RADIUS_FRACTION = 0.08  # rounded corners slide over seams instead of catching
_STILL = np.zeros(2)  # the ground velocity in the air (shared: never written, only replaced)
_STILL.flags.writeable = False


def _clamp(value: float, limit: float) -> float:
    return limit if value > limit else -limit if value < -limit else value


@dataclass
class AvatarState:
    x: float
    y: float
    vx: float
    vy: float
    on_ground: bool
    facing: int  # +1 right, -1 left

    def as_dict(self) -> dict:
        return {"x": self.x, "y": self.y, "vx": self.vx, "vy": self.vy,
                "on_ground": self.on_ground, "facing": self.facing}


class Avatar:
    def __init__(self, space: pymunk.Space, position, size: float, mass: float):
        self.space = space
        self.size = size
        self.body = pymunk.Body(mass, float("inf"))
        self.body.position = tuple(map(float, position))
        r = CORNER_RADIUS_FRACTION * size
        half = size / 2 - r
        self.shape = pymunk.Poly(self.body, [(-half, -half), (half, -half), (half, half), (-half, half)], radius=r)
        self.shape.friction = 0.0
        self.shape.elasticity = 0.0
        self.shape.filter = pymunk.ShapeFilter(categories=CAT_AVATAR, mask=CAT_LEVEL | CAT_OBJECT)
        space.add(self.body, self.shape)
        self._cp_shape = self.shape._shape
        self._shape_a, self._shape_b = _ffi.new("cpShape *[1]"), _ffi.new("cpShape *[1]")
        self.facing = 1
        self.on_ground = False
        self._ground_velocity = np.zeros(2)  # surface velocity under the feet (moving platforms, conveyors)

    def remove(self) -> None:
        self.space.remove(self.shape, self.body)

    @property
    def mass(self) -> float:
        return self.body.mass

    @mass.setter
    def mass(self, value: float) -> None:
        self.body.mass = float(value)

    def state(self) -> AvatarState:
        p, v = self.body.position, self.body.velocity
        return AvatarState(p.x, p.y, v.x, v.y, self.on_ground, self.facing)

    def update_contacts(self) -> None:
        """Find out whether the avatar stands on something (and how fast that moves)."""
        found = []
        mine_p, a_p, b_p = self._cp_shape, self._shape_a, self._shape_b

        # (pymunk's arb.normal and arb.shapes build new wrappers for both shapes on every read:
        # the arbiter's native calls give the same numbers, and only a ground contact's other
        # shape is wrapped)
        def visit(arb: pymunk.Arbiter) -> None:
            cp_arb = arb._arbiter
            ny = _cp.cpArbiterGetNormal(cp_arb).y
            _cp.cpArbiterGetShapes(cp_arb, a_p, b_p)
            # The normal points from shapes[0] to shapes[1]; make it point from the avatar outwards.
            mine = a_p[0] == mine_p
            if not mine:
                ny = -ny
            if ny < -GROUND_NORMAL_Y:
                found.append(pymunk.Shape._from_cp_shape(b_p[0] if mine else a_p[0]))

        self.body.each_arbiter(visit)
        self.on_ground = bool(found)
        if found:
            other = found[0]
            v = other.body.velocity_at_world_point(self.body.position) if other.body.body_type != pymunk.Body.STATIC \
                else pymunk.Vec2d(0, 0)
            sv = getattr(other, "surface_velocity", pymunk.Vec2d(0, 0))
            # pymunk carries what stands on a shape at +surface_velocity (a conveyor belt)
            self._ground_velocity = np.array((v.x + sv.x, v.y + sv.y))
        else:
            self._ground_velocity = _STILL

    def control(self, h: float, move_x: float, params, on_rope: bool) -> None:
        """Apply one substep of horizontal control."""
        if move_x > 0:
            self.facing = 1
        elif move_x < 0:
            self.facing = -1
        v = _cp.cpBodyGetVelocity(self.body._body)  # (body.velocity builds a Vec2d per read)
        if self.on_ground:
            target = move_x * float(params["avatar.move_speed"]) + self._ground_velocity[0]
            dv = _clamp(target - v.x, GROUND_ACCEL * h)
        elif move_x != 0.0:
            accel = float(params["avatar.air_accel"])
            if on_rope:
                dv = move_x * accel * h  # a push: swinging pumps energy like a real swing
            else:
                target = move_x * float(params["avatar.move_speed"])
                # Steer towards the target, never brake a faster flight below it.
                if (target > 0 and v.x >= target) or (target < 0 and v.x <= target):
                    dv = 0.0
                else:
                    dv = _clamp(target - v.x, accel * h)
        else:
            dv = 0.0
        if dv != 0.0:  # setting the velocity wakes a sleeping body: only when it changes
            self.body.velocity = (v.x + dv, v.y)

    def grip(self) -> float:
        """The sideways force (N) the feet can hold against a rope: what the walking control can
        exert (m·GROUND_ACCEL) while they stand still on the ground (static friction); 0 in the
        air or once they slide or walk (faster than GRIP_SLIP_SPEED over the ground)."""
        if not self.on_ground:
            return 0.0
        if abs(self.body.velocity.x - self._ground_velocity[0]) > GRIP_SLIP_SPEED:
            return 0.0
        return self.body.mass * GROUND_ACCEL

    def jump(self, params) -> bool:
        if not self.on_ground:
            return False
        v = self.body.velocity
        self.body.velocity = (v.x, float(params["avatar.jump_speed"]) + self._ground_velocity[1])
        self.on_ground = False
        return True
