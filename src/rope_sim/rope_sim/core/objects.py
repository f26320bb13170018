"""Level objects: crates, moving platforms, conveyors and levers, built from a Tiled object layer.

Each ``LevelObject`` (core/level.py) whose ``type`` is one of :data:`OBJECT_TYPES` becomes pymunk
bodies and shapes in the World's space, category CAT_OBJECT, colliding with the avatar, the rope
points, the level and each other:

- ``crate``: a dynamic box of the object's size; ``mass`` (kg, default 2), ``friction`` (0.7).
- ``platform``: a kinematic box moved back and forth (ping-pong) along a path at ``speed``
  (m/s, default 1). The path is either a rect object plus ``dx``, ``dy`` (m, the far end relative
  to the start), or a polyline object (its points; the box of ``width`` x ``height`` m, default
  1.6 x 0.32, is centred on them). A polygon object is a closed loop, travelled round and round.
- ``conveyor``: a static box whose surface drags what touches it along at ``surface_speed``
  (m/s, + = to the right on its top face; default 1), via pymunk's shape.surface_velocity;
  ``friction`` (0.9).
- ``lever``: a dynamic plank of the object's size pinned to the world by a PivotJoint at its
  centre, or at ``pivot_x``, ``pivot_y`` (m, in the plank's frame from its centre); optional
  ``min_angle``/``max_angle`` (degrees, counter-clockwise, 0 = as drawn) become a
  RotaryLimitJoint; ``mass`` (kg, default 3), ``friction`` (0.7).

Objects with an empty type are decoration and ignored. A non-empty type that is not one of the
above, a non-rectangular shape where a box is meant, or a bad property value raises a
LevelError naming the file and the object; so does a crate or lever overlapping the solid tiles.

Per substep, :meth:`LevelObjects.pre_substep` sets each platform's velocity so that pymunk's own
integration carries it exactly to its path position at the end of the substep (so platforms move
smoothly and carry what stands on them through contact and friction). Path positions of all
platforms come from one vectorised interpolation. A level without objects builds nothing and
the World skips every object call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

from .level import Block, Level, LevelError, LevelObject
from .ropes.base import CAT_OBJECT

# A lever's pin and angle limit correct half their error every 1/60 s. pymunk's default, a
# tenth, let a falling 4 m plank's pin wander 6 mm at 2 substeps (now 1.2 mm), and under a
# hanging avatar's 90 N·m the pin sagged 23 mm and the limit gave 1.35° (now 4 mm and 0.24°).
PIN_ERROR_BIAS = (1.0 - 0.5) ** 60

__all__ = ["OBJECT_TYPES", "ObjectSpec", "LevelObjects", "parse_objects", "build_objects"]

OBJECT_TYPES = ("crate", "platform", "conveyor", "lever")
OBJECT_FILTER = pymunk.ShapeFilter(categories=CAT_OBJECT)  # collides with everything
PLATFORM_SIZE = (1.6, 0.32)  # m: default box of a polyline platform
MAX_MASS = 1.0e6  # kg
MAX_SPEED = 100.0  # m/s
OVERLAP_TOL = 1e-6  # m: a box may touch the solid, not overlap it

_KNOWN = {
    "crate": {"mass", "friction"},
    "platform": {"speed", "dx", "dy", "width", "height", "friction"},
    "conveyor": {"surface_speed", "friction"},
    "lever": {"mass", "friction", "pivot_x", "pivot_y", "min_angle", "max_angle"},
}


@dataclass(frozen=True)
class ObjectSpec:
    """A validated object: what to build, in world metres and SI units."""

    name: str
    type: str
    x: float  # box centre at the start
    y: float
    width: float
    height: float
    mass: float = 0.0
    friction: float = 0.7
    speed: float = 0.0  # platform: m/s along the path; conveyor: surface speed
    path: tuple = ()  # platform: world points of the box centre's path
    loop: bool = False  # platform: closed path (polygon), else ping-pong
    pivot: tuple = (0.0, 0.0)  # lever: pivot in the plank's frame, from its centre
    limits: tuple | None = None  # lever: (min, max) angle in radians


def _where(obj: LevelObject) -> str:
    return f"object '{obj.name}' (type '{obj.type}' at ({obj.x:.3f}, {obj.y:.3f}) m)"


def _number(path: str, obj: LevelObject, key: str, default, lo=None, hi=None, lo_open=False) -> float:
    """A numeric property (Tiled float/int, or a string holding a number)."""
    raw = obj.properties.get(key, default)
    if raw is None:
        raise LevelError(path, f"{_where(obj)}: property '{key}' is required")
    value = raw
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise LevelError(path, f"{_where(obj)}: property '{key}' must be a number, got {raw!r}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LevelError(path, f"{_where(obj)}: property '{key}' must be a finite number, got {raw!r}")
    value = float(value)
    if lo is not None and (value <= lo if lo_open else value < lo):
        rel = ">" if lo_open else ">="
        raise LevelError(path, f"{_where(obj)}: property '{key}' must be {rel} {lo:g}, got {value:g}")
    if hi is not None and value > hi:
        raise LevelError(path, f"{_where(obj)}: property '{key}' must be <= {hi:g}, got {value:g}")
    return value


def _box(path: str, obj: LevelObject) -> None:
    if obj.shape != "rect":
        raise LevelError(path, f"{_where(obj)}: must be a rectangle object, got a {obj.shape}")
    if not (obj.width > 0.0 and obj.height > 0.0):
        raise LevelError(path, f"{_where(obj)}: has no area ({obj.width:g} x {obj.height:g} m)")


def _overlap(path: str, obj: LevelObject, spec: ObjectSpec, blocks: np.ndarray) -> None:
    if not len(blocks):
        return
    hx, hy = spec.width / 2 - OVERLAP_TOL, spec.height / 2 - OVERLAP_TOL
    x0, y0, x1, y1 = blocks.T
    hit = (x0 < spec.x + hx) & (x1 > spec.x - hx) & (y0 < spec.y + hy) & (y1 > spec.y - hy)
    if hit.any():
        b = blocks[int(np.argmax(hit))]
        raise LevelError(path, f"{_where(obj)}: overlaps the solid tiles at x {b[0]:g}..{b[2]:g}, "
                               f"y {b[1]:g}..{b[3]:g} m")


def parse_objects(level: Level) -> list[ObjectSpec]:
    """Validate the level's objects; LevelError (naming file and object) on the first bad one."""
    path = level.path
    blocks = np.array([(b.x0, b.y0, b.x1, b.y1) for b in level.blocks], dtype=float).reshape(-1, 4)
    specs: list[ObjectSpec] = []
    for obj in level.objects:
        kind = obj.type.strip()
        if not kind:
            continue  # decoration
        if kind not in _KNOWN:
            raise LevelError(path, f"{_where(obj)}: unknown object type (known: {', '.join(OBJECT_TYPES)}; "
                                   f"leave the type empty for decoration)")
        unknown = sorted(set(obj.properties) - _KNOWN[kind])
        if unknown:
            raise LevelError(path, f"{_where(obj)}: unknown propert{'y' if len(unknown) == 1 else 'ies'} "
                                   f"{', '.join(repr(u) for u in unknown)} (known: {', '.join(sorted(_KNOWN[kind]))})")
        friction = _number(path, obj, "friction", 0.9 if kind == "conveyor" else 0.7, 0.0, 10.0)
        if kind == "crate":
            _box(path, obj)
            spec = ObjectSpec(obj.name, kind, obj.x, obj.y, obj.width, obj.height,
                              mass=_number(path, obj, "mass", 2.0, 0.0, MAX_MASS, lo_open=True), friction=friction)
            _overlap(path, obj, spec, blocks)
        elif kind == "conveyor":
            _box(path, obj)
            spec = ObjectSpec(obj.name, kind, obj.x, obj.y, obj.width, obj.height, friction=friction,
                              speed=_number(path, obj, "surface_speed", 1.0, -MAX_SPEED, MAX_SPEED))
        elif kind == "lever":
            _box(path, obj)
            px = _number(path, obj, "pivot_x", 0.0)
            py = _number(path, obj, "pivot_y", 0.0)
            if abs(px) > obj.width / 2 or abs(py) > obj.height / 2:
                raise LevelError(path, f"{_where(obj)}: pivot ({px:g}, {py:g}) m lies outside the plank "
                                       f"({obj.width:g} x {obj.height:g} m)")
            limits = None
            if "min_angle" in obj.properties or "max_angle" in obj.properties:
                lo = _number(path, obj, "min_angle", -180.0, -360.0, 360.0)
                hi = _number(path, obj, "max_angle", 180.0, -360.0, 360.0)
                if lo > hi:
                    raise LevelError(path, f"{_where(obj)}: min_angle {lo:g} exceeds max_angle {hi:g} degrees")
                limits = (math.radians(lo), math.radians(hi))
            spec = ObjectSpec(obj.name, kind, obj.x, obj.y, obj.width, obj.height, friction=friction,
                              mass=_number(path, obj, "mass", 3.0, 0.0, MAX_MASS, lo_open=True),
                              pivot=(px, py), limits=limits)
            _overlap(path, obj, spec, blocks)
        else:  # platform
            speed = _number(path, obj, "speed", 1.0, 0.0, MAX_SPEED, lo_open=True)
            if obj.shape in ("polyline", "polygon"):
                if "dx" in obj.properties or "dy" in obj.properties:
                    raise LevelError(path, f"{_where(obj)}: give the path either as a polyline or as dx/dy, not both")
                w = _number(path, obj, "width", PLATFORM_SIZE[0], 0.0, 1e3, lo_open=True)
                h = _number(path, obj, "height", PLATFORM_SIZE[1], 0.0, 1e3, lo_open=True)
                pts = tuple((float(px), float(py)) for px, py in obj.polyline)
                loop = obj.shape == "polygon"
            elif obj.shape == "rect":
                _box(path, obj)
                for key in ("width", "height"):
                    if key in obj.properties:
                        raise LevelError(path, f"{_where(obj)}: property '{key}' is for polyline platforms; "
                                               f"a rectangle platform has the rectangle's size")
                w, h = obj.width, obj.height
                dx = _number(path, obj, "dx", 0.0, -1e4, 1e4)
                dy = _number(path, obj, "dy", 0.0, -1e4, 1e4)
                pts = ((obj.x, obj.y), (obj.x + dx, obj.y + dy))
                loop = False
            else:
                raise LevelError(path, f"{_where(obj)}: a platform is a rectangle (with dx/dy) or a "
                                       f"polyline/polygon path, got a {obj.shape}")
            seg = np.diff(np.array(pts + (pts[:1] if loop else ()), dtype=float).reshape(-1, 2), axis=0)
            if not len(seg) or float(np.hypot(seg[:, 0], seg[:, 1]).sum()) <= 1e-9:
                raise LevelError(path, f"{_where(obj)}: the platform's path has zero length "
                                       f"({len(pts)} distinct point{'s' if len(pts) != 1 else ''}); "
                                       f"give dx/dy or a polyline of two or more points")
            spec = ObjectSpec(obj.name, kind, pts[0][0], pts[0][1], w, h, friction=friction, speed=speed,
                              path=pts, loop=loop)
        specs.append(spec)
    return specs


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
