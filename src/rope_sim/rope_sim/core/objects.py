"""Level objects: crates, moving platforms, conveyors and levers, built from a Tiled object layer.

The level's objects are validated by the table of object types (core/object_types.py: each
type's properties with units, defaults and ranges) into ObjectSpecs, which become pymunk
bodies and shapes in the World's space, category CAT_OBJECT, colliding with the avatar, the
rope points, the level and each other:

- ``crate``: a dynamic box of the object's size.
- ``platform``: a kinematic box moved back and forth (ping-pong) along a path at ``speed``: a
  rect object plus ``dx``, ``dy`` (the far end relative to the start), or a polyline object (the
  box of ``width`` x ``height`` is centred on its points); a polygon is a loop, travelled round.
- ``conveyor``: a static box whose surface drags what touches it along at ``surface_speed``
  (+ = to the right on its top face), via pymunk's shape.surface_velocity.
- ``lever``: a dynamic plank pinned to the world by a PivotJoint at its centre or at
  ``pivot_x``, ``pivot_y``; ``min_angle``/``max_angle`` (counter-clockwise, 0 = as drawn) become
  a RotaryLimitJoint.

Per substep, :meth:`LevelObjects.pre_substep` sets each platform's velocity so that pymunk's own
integration carries it exactly to its path position at the end of the substep (so platforms move
smoothly and carry what stands on them through contact and friction). Path positions of all
platforms come from one vectorised interpolation. A level without objects builds nothing and
the World skips every object call.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymunk

from .level import Block, Level
from .object_types import OBJECT_TYPES, ObjectSpec, parse_objects
from .ropes.base import CAT_OBJECT

# A lever's pin and angle limit correct half their error every 1/60 s. pymunk's default, a
# tenth, let a falling 4 m plank's pin wander 6 mm at 2 substeps (now 1.2 mm), and under a
# hanging avatar's 90 N·m the pin sagged 23 mm and the limit gave 1.35° (now 4 mm and 0.24°).
PIN_ERROR_BIAS = (1.0 - 0.5) ** 60

__all__ = ["OBJECT_TYPES", "ObjectSpec", "LevelObjects", "parse_objects", "build_objects"]

OBJECT_FILTER = pymunk.ShapeFilter(categories=CAT_OBJECT)  # collides with everything


def _box_vertices(w: float, h: float) -> list[tuple[float, float]]:
    return [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]


@dataclass
class _Platforms:
    """All platforms' paths concatenated, so one np.interp finds every box centre."""

    bodies: list
    base: np.ndarray  # (k,) start of each path on the concatenated arc-length axis
    length: np.ndarray  # (k,) path lengths
    speed: np.ndarray  # (k,)
    loop: np.ndarray  # (k,) bool
    s_all: np.ndarray  # concatenated cumulative arc lengths
    x_all: np.ndarray
    y_all: np.ndarray

    @staticmethod
    def build(bodies, specs) -> "_Platforms":
        base, length, s_all, x_all, y_all = [], [], [], [], []
        offset = 0.0
        for sp in specs:
            pts = np.array(sp.path + (sp.path[:1] if sp.loop else ()), dtype=float)
            cum = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))
            base.append(offset)
            length.append(cum[-1])
            s_all.append(offset + cum)
            x_all.append(pts[:, 0])
            y_all.append(pts[:, 1])
            offset += cum[-1] + 1.0  # a gap, never sampled, between two paths
        return _Platforms(bodies, np.array(base), np.array(length), np.array([s.speed for s in specs]),
                          np.array([s.loop for s in specs]), np.concatenate(s_all), np.concatenate(x_all),
                          np.concatenate(y_all))

    def positions(self, t: float) -> np.ndarray:
        """(k, 2) box centres at time t: ping-pong (or loop) at constant speed along the path."""
        u = self.speed * t
        s = np.where(self.loop, np.mod(u, self.length), self.length - np.abs(np.mod(u, 2 * self.length) - self.length))
        q = self.base + s
        return np.column_stack((np.interp(q, self.s_all, self.x_all), np.interp(q, self.s_all, self.y_all)))


@dataclass
class LevelObjects:
    """The built objects of one World and their clock."""

    space: pymunk.Space
    specs: list
    bodies: list = field(default_factory=list)  # one per spec, in order (conveyors: the static body)
    shapes: list = field(default_factory=list)
    constraints: list = field(default_factory=list)
    t: float = 0.0

    def __post_init__(self) -> None:
        space = self.space
        platform_bodies, platform_specs = [], []
        self.boxes: list[tuple[pymunk.Body, float, float]] = []  # moving boxes: body, half w, half h
        self.static_blocks: list[Block] = []
        for sp in self.specs:
            verts = _box_vertices(sp.width, sp.height)
            if sp.type == "conveyor":
                body = space.static_body
                shape = pymunk.Poly(body, [(sp.x + vx, sp.y + vy) for vx, vy in verts])
                shape.surface_velocity = (sp.speed, 0.0)
                self.static_blocks.append(Block(sp.x - sp.width / 2, sp.y - sp.height / 2,
                                                sp.x + sp.width / 2, sp.y + sp.height / 2))
                new = [shape]
            else:
                if sp.type == "platform":
                    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                    platform_bodies.append(body)
                    platform_specs.append(sp)
                else:
                    body = pymunk.Body(sp.mass, pymunk.moment_for_box(sp.mass, (sp.width, sp.height)))
                body.position = (sp.x, sp.y)
                shape = pymunk.Poly(body, verts)
                new = [body, shape]
                self.boxes.append((body, sp.width / 2, sp.height / 2))
                if sp.type == "lever":
                    px, py = sp.pivot
                    pin = pymunk.PivotJoint(space.static_body, body, (sp.x + px, sp.y + py), (px, py))
                    pin.collide_bodies = False
                    pin.error_bias = PIN_ERROR_BIAS
                    new.append(pin)
                    self.constraints.append(pin)
                    if sp.limits is not None:
                        lim = pymunk.RotaryLimitJoint(space.static_body, body, sp.limits[0], sp.limits[1])
                        lim.error_bias = PIN_ERROR_BIAS
                        new.append(lim)
                        self.constraints.append(lim)
            shape.friction = sp.friction
            shape.elasticity = 0.0
            shape.filter = OBJECT_FILTER
            space.add(*new)
            self.bodies.append(body)
            self.shapes.append(shape)
        self._platforms = _Platforms.build(platform_bodies, platform_specs) if platform_bodies else None
        self._start = [(b.position, b.angle) for b, _, _ in self.boxes]

    # --- stepping -------------------------------------------------------------------
    def pre_substep(self, h: float) -> None:
        """Before space.step(h): aim every platform at its path position at t + h."""
        pf = self._platforms
        self.t += h
        if pf is None:
            return
        target = pf.positions(self.t)
        for body, (tx, ty) in zip(pf.bodies, target.tolist()):  # pymunk sets bodies one at a time
            p = body.position
            body.velocity = ((tx - p.x) / h, (ty - p.y) / h)

    def reset(self) -> None:
        """Everything back to where the level put it, at rest, clock at 0."""
        self.t = 0.0
        for (body, _, _), (pos, angle) in zip(self.boxes, self._start):
            body.position = pos
            body.angle = angle
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0

    # --- geometry for the ropes --------------------------------------------------------
    def box_geometry(self) -> tuple[list, np.ndarray]:
        """The moving boxes (crates, platforms, levers): bodies and their world corners (k, 4, 2)."""
        if not self.boxes:
            return [], np.zeros((0, 4, 2))
        state = np.array([(b.position.x, b.position.y, b.angle, hw, hh) for b, hw, hh in self.boxes])
        c, s = np.cos(state[:, 2]), np.sin(state[:, 2])
        lx = state[:, 3:4] * np.array([-1.0, 1.0, 1.0, -1.0])
        ly = state[:, 4:5] * np.array([-1.0, -1.0, 1.0, 1.0])
        wx = state[:, 0:1] + c[:, None] * lx - s[:, None] * ly
        wy = state[:, 1:2] + s[:, None] * lx + c[:, None] * ly
        return [b for b, _, _ in self.boxes], np.stack((wx, wy), axis=-1)

    def static_corners(self) -> np.ndarray:
        """Corners of the static object blocks (conveyors), (k, 2): wrap candidates like the level's."""
        if not self.static_blocks:
            return np.zeros((0, 2))
        return np.array([(x, y) for b in self.static_blocks for x, y in
                         ((b.x0, b.y0), (b.x1, b.y0), (b.x1, b.y1), (b.x0, b.y1))], dtype=float)

    # --- state --------------------------------------------------------------------
    def energy(self, gravity: float) -> float:
        e = 0.0
        for body, _, _ in self.boxes:
            if body.body_type == pymunk.Body.DYNAMIC:
                v = body.velocity
                e += 0.5 * body.mass * (v.x * v.x + v.y * v.y) + 0.5 * body.moment * body.angular_velocity ** 2
                e += body.mass * gravity * body.position.y
        return e

    def state(self) -> list[dict]:
        out = []
        for sp, body in zip(self.specs, self.bodies):
            if sp.type == "conveyor":
                out.append({"name": sp.name, "type": sp.type, "x": sp.x, "y": sp.y, "angle": 0.0})
            else:
                p = body.position
                out.append({"name": sp.name, "type": sp.type, "x": p.x, "y": p.y, "angle": body.angle})
        return out

    def faults(self, bounds) -> list[int]:
        """Indices (into ``boxes``) of dynamic boxes with a non-finite state or outside ``bounds``."""
        if not self.boxes:
            return []
        st = np.array([(b.position.x, b.position.y, b.velocity.x, b.velocity.y) for b, _, _ in self.boxes])
        x0, y0, x1, y1 = bounds
        bad = ~np.all(np.isfinite(st), axis=1) | (st[:, 0] < x0) | (st[:, 0] > x1) | (st[:, 1] < y0) | (st[:, 1] > y1)
        return np.flatnonzero(bad).tolist()

    def respawn(self, i: int) -> None:
        body, _, _ = self.boxes[i]
        pos, angle = self._start[i]
        body.position, body.angle = pos, angle
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0


def build_objects(space: pymunk.Space, level: Level) -> LevelObjects | None:
    """Validate and build the level's objects; None when there are none (nothing to step)."""
    specs = parse_objects(level)
    if not specs:
        return None
    return LevelObjects(space, specs)
