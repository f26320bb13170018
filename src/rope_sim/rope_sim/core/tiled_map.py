"""A Tiled map (.tmx, .tmj/.json) -> Level: layers through pytiled-parser, then our rules.

:func:`tiled_limits.read_document` checks the file first (sizes, header, compressed data). The
layers are walked here (groups add their offsets, as in Tiled) and each tile layer and each
object is handed to pytiled-parser on its own, so that whatever it cannot read is reported
with the layer or object named. Our rules then apply: which tile layers collide (the ``solid``
layer property), objects in world metres, exactly one ``spawn``.

World frame (REP 103): metres, x right, y up, origin at the bottom-left corner of the map.
Tiled works in pixels with y down, so a point becomes ``x_m = x_px / ppm`` and
``y_m = (map_height_px - y_px) / ppm`` (for infinite maps, relative to the chunks' box).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytiled_parser.tiled_object as tiled
from pytiled_parser.parsers.json import layer as json_layer
from pytiled_parser.parsers.json import tiled_object as json_object
from pytiled_parser.parsers.tmx import layer as tmx_layer
from pytiled_parser.parsers.tmx import tiled_object as tmx_object

from .level import SPAWN_NAME, Level, LevelError, LevelObject, build_level, is_positive_number
from .tiled_limits import Document, read_document
from .tiled_properties import json_properties, tmx_properties

__all__ = ["load_tiled", "SOLID_PROPERTY"]

#: Boolean layer property choosing which tile layers collide (see :func:`solid_layers`).
SOLID_PROPERTY = "solid"

# Tiled stores flip/rotation flags in the top 4 bits of a gid; the tile id is the rest.
_GID_MASK = 0x0FFFFFFF
_GID_MAX = 0xFFFFFFFF
_LABELS = {"tile": "layer", "objects": "object layer", "group": "group"}
_SHAPES = {tiled.Rectangle: "rect", tiled.Ellipse: "ellipse", tiled.Point: "point", tiled.Polygon: "polygon",
           tiled.Polyline: "polyline", tiled.Tile: "tile", tiled.Text: "text"}


@dataclass
class _Layer:
    """A tile or object layer found by the walk, with its accumulated pixel offset."""

    kind: str  # "tile" or "objects"
    raw: object  # the XML element or JSON dict
    where: str
    ox: float
    oy: float
    solid: bool | None  # its own 'solid' property, else its nearest group's, else None


def load_tiled(path: str) -> Level:
    """Load a Tiled map; LevelError naming the file and the field for any unusable input."""
    doc = read_document(path)
    props = _props(doc, doc.root, "map")
    ppm = _pixels_per_meter(path, props)
    layers = list(_walk(doc, doc.root))
    tile_layers = [la for la in layers if la.kind == "tile"]
    if not tile_layers:
        raise LevelError(path, "map has no tile layer")
    colliding = solid_layers(tile_layers)
    solid_top = np.zeros((doc.rows, doc.cols), dtype=bool)  # Tiled order: row 0 is the TOP row
    for layer in tile_layers:
        mask = _tile_mask(doc, layer)  # every layer is read: a broken scenery layer is a broken map
        if layer not in colliding:
            continue
        if layer.ox or layer.oy:
            # A shifted layer's tiles are off the grid; silently snapping them would move the solid.
            raise LevelError(path, f"{layer.where} has a pixel offset ({layer.ox:g}, {layer.oy:g}); "
                                   f"tile layers that collide must not be offset")
        solid_top |= mask
    objects = [obj for la in layers if la.kind == "objects" for obj in _layer_objects(doc, la, ppm)]
    spawns = [o for o in objects if o.name == SPAWN_NAME]
    if not spawns:
        raise LevelError(path, f"no object named '{SPAWN_NAME}' (add one to an object layer)")
    if len(spawns) > 1:
        raise LevelError(path, f"{len(spawns)} objects are named '{SPAWN_NAME}'; exactly one is allowed")
    rest = tuple(o for o in objects if o.name != SPAWN_NAME)
    return build_level(path, solid_top[::-1], doc.tile_px / ppm, ppm, (spawns[0].x, spawns[0].y), rest)


def solid_layers(layers: list) -> list:
    """The tile layers that collide: the designer's choice by the boolean ``solid`` property.

    When any tile layer has ``solid = true``, exactly those collide; otherwise every tile layer
    collides except those with ``solid = false`` (so a map without the property is all solid).
    """
    if any(la.solid is True for la in layers):
        return [la for la in layers if la.solid is True]
    return [la for la in layers if la.solid is not False]


# --------------------------------------------------------------------------------------------
# layers


def _walk(doc: Document, parent, ox: float = 0.0, oy: float = 0.0, solid: bool | None = None, depth: int = 0):
    """Yield the tile and object layers in document order; groups are descended into."""
    if depth > 64:
        raise LevelError(doc.path, "group layers nested more than 64 deep")
    if doc.fmt == "tmx":
        kinds = {"layer": "tile", "objectgroup": "objects", "group": "group"}
        children = [(kinds[c.tag], c, c.attrib) for c in parent if c.tag in kinds]
    else:
        kinds = {"tilelayer": "tile", "objectgroup": "objects", "group": "group"}
        children = [(kinds[c["type"]], c, c) for c in parent.get("layers", []) if str(c.get("type")) in kinds]
    for kind, raw, attrs in children:
        where = f"{_LABELS[kind]} '{attrs.get('name', '')}'"
        dx = _number(doc.path, attrs.get("offsetx", 0.0), f"{where} offsetx")
        dy = _number(doc.path, attrs.get("offsety", 0.0), f"{where} offsety")
        own = _solid_flag(doc.path, _props(doc, raw, where), where)
        flag = solid if own is None else own
        if kind == "group":
            yield from _walk(doc, raw, ox + dx, oy + dy, flag, depth + 1)
        else:
            yield _Layer(kind, raw, where, ox + dx, oy + dy, flag)


def _solid_flag(path: str, props: dict, where: str) -> bool | None:
    if SOLID_PROPERTY not in props:
        return None
    value = props[SOLID_PROPERTY]
    if isinstance(value, str) and value in ("true", "false"):  # added with Tiled's default type, string
        value = value == "true"
    if not isinstance(value, bool):
        raise LevelError(path, f"{where} property '{SOLID_PROPERTY}' must be true or false "
                               f"(a bool property), got {value!r}")
    return value


def _tile_mask(doc: Document, layer: _Layer) -> np.ndarray:
    """The layer's non-empty cells as a bool [rows, cols] array in Tiled (top-down) order."""
    if doc.infinite and doc.fmt == "tmx" and not layer.raw.find("data").findall("chunk"):
        # Tiled saves an empty infinite layer without chunks, which the library cannot read.
        return np.zeros((doc.rows, doc.cols), dtype=bool)
    parsed = _library(doc, layer.where, tmx_layer.parse if doc.fmt == "tmx" else json_layer.parse, layer.raw)
    if not doc.infinite:
        return _gids(doc.path, parsed.data, doc.cols, doc.rows, f"{layer.where} data") != 0
    mask = np.zeros((doc.rows, doc.cols), dtype=bool)
    for chunk in parsed.chunks or []:
        where = f"{layer.where} chunk at ({chunk.coordinates.x}, {chunk.coordinates.y})"
        w, h = int(chunk.size.width), int(chunk.size.height)
        c0, r0 = int(chunk.coordinates.x) - doc.col0, int(chunk.coordinates.y) - doc.row0
        mask[r0:r0 + h, c0:c0 + w] |= _gids(doc.path, chunk.data, w, h, where) != 0
    return mask


def _gids(path: str, data, cols: int, rows: int, where: str) -> np.ndarray:
    """Tile ids (flip flags cleared) of a cols x rows block given as the library's row lists."""
    if not isinstance(data, list) or not all(isinstance(row, list) for row in data):
        raise LevelError(path, f"{where}: no tile data")
    count = sum(len(row) for row in data)
    if count != cols * rows or any(len(row) != cols for row in data):
        raise LevelError(path, f"{where} has {count} tiles, expected {cols * rows}")
    try:
        gids = np.array(data)
    except (ValueError, OverflowError):
        gids = np.array(data, dtype=object)
    if gids.dtype.kind not in "iu" or (gids.size and (gids.min() < 0 or gids.max() > _GID_MAX)):
        flat = gids.reshape(-1).tolist()
        i = next(k for k, v in enumerate(flat)
                 if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= _GID_MAX)
        raise LevelError(path, f"{where}: tile #{i + 1} is not a 32-bit tile id: {str(flat[i])[:20]!r}")
    return gids.astype(np.int64) & _GID_MASK


def _library(doc: Document, where: str, parse, raw):
    """Run one pytiled-parser function; whatever it raises becomes a LevelError naming ``where``."""
    try:
        return parse(raw, "utf-8", Path(doc.path).parent)
    except LevelError:
        raise
    except Exception as exc:  # noqa: BLE001 - whatever the library raises is the file's fault
        raise LevelError(doc.path, f"{where} could not be read ({type(exc).__name__}: {exc})") from None


def _props(doc: Document, raw, where: str) -> dict:
    if doc.fmt == "tmx":
        return tmx_properties(doc.path, raw, where)
    return json_properties(doc.path, raw, where)


# --------------------------------------------------------------------------------------------
# objects


def _layer_objects(doc: Document, layer: _Layer, ppm: float) -> list:
    if doc.fmt == "tmx":
        raws = layer.raw.findall("object")
    else:
        raws = layer.raw.get("objects", [])
        if not isinstance(raws, list) or not all(isinstance(r, dict) for r in raws):
            raise LevelError(doc.path, f"{layer.where}: \"objects\" must be a list of objects")
    return [_object(doc, raw, layer, ppm) for raw in raws]


def _object(doc: Document, raw, layer: _Layer, ppm: float) -> LevelObject:
    """Check one raw object, hand it to the library, and place what it read in the world."""
    path = doc.path
    attrs = raw.attrib if doc.fmt == "tmx" else raw
    where = f"object '{attrs.get('name', '')}' (id {attrs.get('id', '?')})"
    if attrs.get("template") is not None:
        # The template is another file, outside our size checks; detaching it is one click.
        raise LevelError(path, f"{where} uses a template, which is not supported "
                               f"(detach it from the template in Tiled)")
    _object_fields(path, doc.fmt, attrs, where)
    if doc.fmt == "tmx":
        _check_points(path, raw, where)
    parser = tmx_object.parse if doc.fmt == "tmx" else json_object.parse
    props = _props(doc, raw, where)  # first: the library's own reading of them is lenient
    obj = _library(doc, where, parser, raw)
    frame = _Frame(ppm, doc.rows * doc.tile_px, doc.col0 * doc.tile_px, doc.row0 * doc.tile_px)
    return _place(path, where, obj, props, layer, frame)


@dataclass(frozen=True)
class _Frame:
    """Tiled pixels (y down, from tile (0, 0)) -> world metres (y up, from the map's corner)."""

    ppm: float
    map_h_px: float
    x0_px: float  # pixel position of the map's top-left cell (non-zero for infinite maps)
    y0_px: float

    def world(self, px: float, py: float) -> tuple:
        return (px - self.x0_px) / self.ppm, (self.map_h_px - (py - self.y0_px)) / self.ppm


def _place(path: str, where: str, obj, props: dict, layer: _Layer, frame: _Frame) -> LevelObject:
    """The library's object as a LevelObject: its centre, size and points in metres."""
    x = _number(path, obj.coordinates.x, f"{where} x") + layer.ox
    y = _number(path, obj.coordinates.y, f"{where} y") + layer.oy
    w = _number(path, obj.size.width, f"{where} width")
    h = _number(path, obj.size.height, f"{where} height")
    rot = _number(path, obj.rotation, f"{where} rotation")
    if w < 0 or h < 0:
        raise LevelError(path, f"{where} has a negative size ({w:g}x{h:g} px)")
    shape = _SHAPES.get(type(obj), "rect")
    name, otype = str(obj.name or ""), str(obj.class_ or "")
    if shape in ("polygon", "polyline"):
        pts = [(_number(path, p.x, f"{where} point"), _number(path, p.y, f"{where} point")) for p in obj.points]
        if not pts:
            raise LevelError(path, f"{where}: polyline/polygon has no points")
        # Points are relative to the object's origin and rotate about it (clockwise on screen).
        c, s = math.cos(math.radians(rot)), math.sin(math.radians(rot))
        world = tuple(frame.world(x + px * c - py * s, y + px * s + py * c) for px, py in pts)
        xs, ys = [p[0] for p in world], [p[1] for p in world]
        return LevelObject(name, otype, (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2,
                           max(xs) - min(xs), max(ys) - min(ys), props, world, shape)
    if shape == "point":
        px, py = frame.world(x, y)
        return LevelObject(name, otype, px, py, 0.0, 0.0, props, (), "point")
    if rot != 0:
        # LevelObject describes axis-aligned boxes; a silently un-rotated box would be wrong.
        raise LevelError(path, f"{where} is rotated ({rot:g} deg); only polyline, polygon and point "
                               f"objects may be rotated")
    top = y - h if shape == "tile" else y  # tile objects are anchored at their bottom-left corner
    cx, cy = frame.world(x + w / 2, top + h / 2)
    m_per_px = 1.0 / frame.ppm  # w * (1/ppm), not w / ppm: sizes stay bit for bit what older recordings saw
    return LevelObject(name, otype, cx, cy, w * m_per_px, h * m_per_px, props, (), shape)


def _object_fields(path: str, fmt: str, attrs, where: str) -> None:
    """Check the numeric fields before the library reads them; give hand-written maps the
    defaults of the fields Tiled always writes and the library requires."""
    kind = "attribute" if fmt == "tmx" else "field"
    for key in ("x", "y", "width", "height", "rotation"):
        if key in attrs:
            _number(path, attrs[key], f"{where} {kind} '{key}'")
    if fmt == "tmx":
        for key in ("id", "x", "y"):
            attrs.setdefault(key, "0")
        if "width" in attrs or "height" in attrs:
            attrs.setdefault("width", "0")
            attrs.setdefault("height", "0")
    else:
        for key, value in (("id", 0), ("x", 0.0), ("y", 0.0), ("width", 0.0), ("height", 0.0),
                           ("rotation", 0.0), ("name", ""), ("visible", True)):
            attrs.setdefault(key, value)


def _check_points(path: str, elem, where: str) -> None:
    """A TMX polyline/polygon's 'points' must be 'x,y' pairs of finite numbers, one or more."""
    poly = elem.find("polygon")
    if poly is None:
        poly = elem.find("polyline")
    if poly is None:
        return
    pairs = poly.get("points", "").split()
    if not pairs:
        raise LevelError(path, f"{where}: polyline/polygon has no points")
    for pair in pairs:
        parts = pair.split(",")
        try:
            if len(parts) != 2 or not all(math.isfinite(float(v)) for v in parts):
                raise ValueError
        except ValueError:
            raise LevelError(path, f"{where}: bad point {pair[:30]!r} in 'points'") from None
    poly.set("points", " ".join(pairs))  # the library splits on single spaces


def _number(path: str, value, what: str) -> float:
    """A finite number (a TMX attribute arrives as text)."""
    try:
        number = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise LevelError(path, f"{what} must be a finite number, got {str(value)[:30]!r}")
    return number


def _pixels_per_meter(path: str, props: dict) -> float:
    if "pixels_per_meter" not in props:
        raise LevelError(path, "map property 'pixels_per_meter' missing (add a float map property, e.g. 50)")
    value = props["pixels_per_meter"]
    if isinstance(value, str):  # Tiled's default property type is string; accept a number in it
        try:
            value = float(value)
        except ValueError:
            pass
    if not is_positive_number(value):
        raise LevelError(path, f"map property 'pixels_per_meter' must be a finite number > 0, "
                               f"got {props['pixels_per_meter']!r}")
    return float(value)
