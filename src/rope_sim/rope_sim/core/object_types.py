"""The table of level object types: each type's properties, units, defaults and checks in one place.

A Tiled object whose type (class) is a key of :data:`TYPES` becomes an :class:`ObjectSpec`;
``core/objects.py`` builds the pymunk bodies from the specs. An object with an empty type is
decoration and ignored; any other type, a property the type does not know, a value outside its
range, or a shape the type cannot take is a LevelError naming the file and the object.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .level import Level, LevelError, LevelObject

__all__ = ["Prop", "ObjectType", "TYPES", "OBJECT_TYPES", "ObjectSpec", "parse_objects", "PLATFORM_SIZE"]

PLATFORM_SIZE = (1.6, 0.32)  # m: default box of a polyline platform
MAX_MASS = 1.0e6  # kg
MAX_SPEED = 100.0  # m/s
OVERLAP_TOL = 1e-6  # m: a box may touch the solid, not overlap it


@dataclass(frozen=True)
class Prop:
    """One numeric object property: default (None = required), unit and allowed range."""

    default: float | None
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # the range excludes ``lo`` itself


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


class _Reader:
    """Reads the properties of one object against its type's table row."""

    def __init__(self, path: str, obj: LevelObject, props: dict):
        self.path, self.obj, self.props = path, obj, props
        self.kind = obj.type.strip()

    def where(self) -> str:
        o = self.obj
        return f"object '{o.name}' (type '{o.type}' at ({o.x:.3f}, {o.y:.3f}) m)"

    def fail(self, problem: str) -> LevelError:
        return LevelError(self.path, f"{self.where()}: {problem}")

    def has(self, key: str) -> bool:
        return key in self.obj.properties

    def __call__(self, key: str) -> float:
        """The property as a float (Tiled float/int, or a string holding a number), range-checked."""
        spec = self.props[key]
        raw = self.obj.properties.get(key, spec.default)
        if raw is None:
            raise self.fail(f"property '{key}' is required")
        value = raw
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                raise self.fail(f"property '{key}' must be a number, got {raw!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"property '{key}' must be a finite number, got {raw!r}")
        value = float(value)
        if spec.lo is not None and (value <= spec.lo if spec.lo_open else value < spec.lo):
            raise self.fail(f"property '{key}' must be {'>' if spec.lo_open else '>='} {spec.lo:g}, got {value:g}")
        if spec.hi is not None and value > spec.hi:
            raise self.fail(f"property '{key}' must be <= {spec.hi:g}, got {value:g}")
        return value

    def box(self) -> None:
        """The object must be a rectangle with an area."""
        o = self.obj
        if o.shape != "rect":
            raise self.fail(f"must be a rectangle object, got a {o.shape}")
        if not (o.width > 0.0 and o.height > 0.0):
            raise self.fail(f"has no area ({o.width:g} x {o.height:g} m)")


# --------------------------------------------------------------------------------------------
# one function per type: geometry and the checks that involve several properties


def _crate(r: _Reader, friction: float) -> ObjectSpec:
    r.box()
    o = r.obj
    return ObjectSpec(o.name, r.kind, o.x, o.y, o.width, o.height, mass=r("mass"), friction=friction)


def _conveyor(r: _Reader, friction: float) -> ObjectSpec:
    r.box()
    o = r.obj
    return ObjectSpec(o.name, r.kind, o.x, o.y, o.width, o.height, friction=friction, speed=r("surface_speed"))


def _lever(r: _Reader, friction: float) -> ObjectSpec:
    r.box()
    o = r.obj
    px, py = r("pivot_x"), r("pivot_y")
    if abs(px) > o.width / 2 or abs(py) > o.height / 2:
        raise r.fail(f"pivot ({px:g}, {py:g}) m lies outside the plank ({o.width:g} x {o.height:g} m)")
    limits = None
    if r.has("min_angle") or r.has("max_angle"):
        lo, hi = r("min_angle"), r("max_angle")
        if lo > hi:
            raise r.fail(f"min_angle {lo:g} exceeds max_angle {hi:g} degrees")
        limits = (math.radians(lo), math.radians(hi))
    return ObjectSpec(o.name, r.kind, o.x, o.y, o.width, o.height, friction=friction, mass=r("mass"),
                      pivot=(px, py), limits=limits)


def _platform(r: _Reader, friction: float) -> ObjectSpec:
    o = r.obj
    speed = r("speed")
    if o.shape in ("polyline", "polygon"):
        if r.has("dx") or r.has("dy"):
            raise r.fail("give the path either as a polyline or as dx/dy, not both")
        w, h = r("width"), r("height")
        pts = tuple((float(px), float(py)) for px, py in o.polyline)
        loop = o.shape == "polygon"
    elif o.shape == "rect":
        r.box()
        for key in ("width", "height"):
            if r.has(key):
                raise r.fail(f"property '{key}' is for polyline platforms; a rectangle platform has "
                             f"the rectangle's size")
        w, h = o.width, o.height
        dx, dy = r("dx"), r("dy")
        pts = ((o.x, o.y), (o.x + dx, o.y + dy))
        loop = False
    else:
        raise r.fail(f"a platform is a rectangle (with dx/dy) or a polyline/polygon path, got a {o.shape}")
    seg = np.diff(np.array(pts + (pts[:1] if loop else ()), dtype=float).reshape(-1, 2), axis=0)
    if not len(seg) or float(np.hypot(seg[:, 0], seg[:, 1]).sum()) <= 1e-9:
        raise r.fail(f"the platform's path has zero length ({len(pts)} distinct point{'s' if len(pts) != 1 else ''}); "
                     f"give dx/dy or a polyline of two or more points")
    return ObjectSpec(o.name, r.kind, pts[0][0], pts[0][1], w, h, friction=friction, speed=speed, path=pts, loop=loop)


@dataclass(frozen=True)
class ObjectType:
    """One row of the table: the type's properties and the function that makes its spec."""

    props: dict  # property name -> Prop
    make: Callable[[_Reader, float], ObjectSpec]
    solid_overlap_checked: bool  # dynamic boxes must not start inside the solid tiles


def _friction(default: float) -> Prop:
    return Prop(default, "", 0.0, 10.0)


#: The object types, their properties (unit, default, range) and builders: the one source of truth.
TYPES: dict[str, ObjectType] = {
    "crate": ObjectType({"mass": Prop(2.0, "kg", 0.0, MAX_MASS, lo_open=True), "friction": _friction(0.7)},
                        _crate, True),
    "platform": ObjectType({"speed": Prop(1.0, "m/s", 0.0, MAX_SPEED, lo_open=True),
                            "dx": Prop(0.0, "m", -1e4, 1e4), "dy": Prop(0.0, "m", -1e4, 1e4),
                            "width": Prop(PLATFORM_SIZE[0], "m", 0.0, 1e3, lo_open=True),
                            "height": Prop(PLATFORM_SIZE[1], "m", 0.0, 1e3, lo_open=True),
                            "friction": _friction(0.7)}, _platform, False),
    "conveyor": ObjectType({"surface_speed": Prop(1.0, "m/s", -MAX_SPEED, MAX_SPEED), "friction": _friction(0.9)},
                           _conveyor, False),
    "lever": ObjectType({"mass": Prop(3.0, "kg", 0.0, MAX_MASS, lo_open=True), "friction": _friction(0.7),
                         "pivot_x": Prop(0.0, "m"), "pivot_y": Prop(0.0, "m"),
                         "min_angle": Prop(-180.0, "deg", -360.0, 360.0), "max_angle": Prop(180.0, "deg", -360.0, 360.0)},
                        _lever, True),
}
OBJECT_TYPES = tuple(TYPES)


def parse_objects(level: Level) -> list[ObjectSpec]:
    """Validate the level's objects; LevelError (naming file and object) on the first bad one."""
    blocks = np.array([(b.x0, b.y0, b.x1, b.y1) for b in level.blocks], dtype=float).reshape(-1, 4)
    specs: list[ObjectSpec] = []
    for obj in level.objects:
        kind = obj.type.strip()
        if not kind:
            continue  # decoration
        row = TYPES.get(kind)
        r = _Reader(level.path, obj, row.props if row else {})
        if row is None:
            raise r.fail(f"unknown object type (known: {', '.join(OBJECT_TYPES)}; leave the type empty for decoration)")
        unknown = sorted(set(obj.properties) - set(row.props))
        if unknown:
            raise r.fail(f"unknown propert{'y' if len(unknown) == 1 else 'ies'} {', '.join(repr(u) for u in unknown)} "
                         f"(known: {', '.join(sorted(row.props))})")
        spec = row.make(r, r("friction"))
        if row.solid_overlap_checked:
            _overlap(r, spec, blocks)
        specs.append(spec)
    return specs


def _overlap(r: _Reader, spec: ObjectSpec, blocks: np.ndarray) -> None:
    if not len(blocks):
        return
    hx, hy = spec.width / 2 - OVERLAP_TOL, spec.height / 2 - OVERLAP_TOL
    x0, y0, x1, y1 = blocks.T
    hit = (x0 < spec.x + hx) & (x1 > spec.x - hx) & (y0 < spec.y + hy) & (y1 > spec.y - hy)
    if hit.any():
        b = blocks[int(np.argmax(hit))]
        raise r.fail(f"overlaps the solid tiles at x {b[0]:g}..{b[2]:g}, y {b[1]:g}..{b[3]:g} m")
