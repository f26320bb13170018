"""Tiled maps (.tmx) -> solid tile grid, merged static blocks, spawn point and objects.

World frame (REP 103): metres, x right, y up, origin at the bottom-left corner of the map.
Tiled works in pixels with y down from the top-left corner, so every coordinate read from a map
goes through ``x_m = x_px / ppm`` and ``y_m = (map_height_px - y_px) / ppm``.

The solid grid is stored bottom-up (``solid[0]`` is the bottom row) so that ``solid[row, col]``
is the tile spanning ``[col*ts, (col+1)*ts] x [row*ts, (row+1)*ts]`` in world metres.

Parsing uses only the standard library (ElementTree, base64, zlib) and numpy. Every problem with
the input is reported as a :class:`LevelError` naming the file and what is wrong with it; nothing
else escapes :func:`load_level`.
"""
from __future__ import annotations

import base64
import binascii
import math
import os
import re
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

__all__ = [
    "LevelError",
    "Block",
    "LevelObject",
    "Level",
    "load_level",
    "merge_tiles",
    "MAX_MAP_TILES",
    "SPAWN_NAME",
]

#: Largest map side in tiles. Checked before anything is allocated, so a map claiming
#: absurd dimensions fails fast instead of exhausting memory.
MAX_MAP_TILES = 4096

#: Name of the object whose centre is the avatar's start.
SPAWN_NAME = "spawn"

# Tiled stores flip/rotation flags in the top 4 bits of a gid; the tile id is the rest.
_GID_MASK = 0x0FFFFFFF
_GID_MAX = 0xFFFFFFFF
# Tolerance (in tiles) for deciding that a point lies on a tile edge rather than inside a tile.
_EDGE_EPS = 1e-9


class LevelError(ValueError):
    """A level could not be loaded or built. ``path`` is the file, ``problem`` what is wrong."""

    def __init__(self, path: str, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path or '<in-memory level>'}: {problem}")


@dataclass(frozen=True)
class Block:
    """An axis-aligned solid rectangle in world metres (x0 < x1, y0 < y1)."""

    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class LevelObject:
    """One object of a Tiled object group, converted to world metres.

    ``x, y`` is the centre of the object (of its bounding box for polylines/polygons; the point
    itself for point objects). ``type`` is Tiled's object type/class (the ``type`` attribute;
    maps saved by Tiled 1.9 call it ``class``). ``properties`` holds the custom properties with their Tiled types
    (int, float, bool, str; a class property becomes a nested dict). ``polyline`` holds the
    world points of polyline/polygon objects, else ``()``. ``shape`` says which Tiled object kind
    it was: rect, ellipse, point, polyline, polygon, tile or text.
    """

    name: str
    type: str
    x: float
    y: float
    width: float
    height: float
    # Excluded from hashing: a dict is unhashable, and the other fields identify an object.
    properties: dict = field(default_factory=dict, hash=False)
    polyline: tuple = ()
    shape: str = "rect"


@dataclass(frozen=True)
class Level:
    """A loaded level: the solid grid, its merged blocks, the spawn point and the objects."""

    path: str
    width: float
    height: float
    pixels_per_meter: float
    tile_size: float
    # Not compared: numpy arrays have no boolean ==, and ``blocks`` already describes the grid.
    solid: np.ndarray = field(compare=False, repr=False)
    blocks: tuple[Block, ...]
    spawn: tuple[float, float]
    objects: tuple[LevelObject, ...]
    tile_count: int

    @staticmethod
    def from_grid(solid, tile_size: float, spawn, objects: Sequence[LevelObject] = (), path: str = "",
                  pixels_per_meter: float = 50.0) -> "Level":
        """Build a level from a boolean grid whose row 0 is the bottom row (for tests).

        Raises LevelError for an empty or oversized grid, a bad tile size or scale, or a spawn
        outside the map or inside the solid.
        """
        try:
            grid = np.array(solid, dtype=bool)  # a private copy: the caller may mutate theirs
        except (TypeError, ValueError) as exc:
            raise LevelError(path, f"solid grid is not a boolean array ({exc})") from None
        if grid.ndim != 2:
            raise LevelError(path, f"solid grid must be 2-D, got shape {grid.shape}")
        _check_size(path, grid.shape[1], grid.shape[0])
        for name, value in (("tile_size", tile_size), ("pixels_per_meter", pixels_per_meter)):
            if not _is_positive_number(value):
                raise LevelError(path, f"{name} must be a finite number > 0, got {value!r}")
        try:
            sx, sy = (float(v) for v in spawn)
        except (TypeError, ValueError):
            raise LevelError(path, f"spawn must be an (x, y) pair of numbers, got {spawn!r}") from None
        return _build(path, grid, float(tile_size), float(pixels_per_meter), (sx, sy), tuple(objects))

    def tile_blocks(self) -> tuple[Block, ...]:
        """One Block per solid tile, un-merged (the prototype's layout; for benchmarks)."""
        xs = _grid_lines(self.solid.shape[1], self.tile_size, self.pixels_per_meter)
        ys = _grid_lines(self.solid.shape[0], self.tile_size, self.pixels_per_meter)
        rows, cols = np.nonzero(self.solid)
        return tuple(Block(xs[c], ys[r], xs[c + 1], ys[r + 1])
                     for r, c in zip(rows.tolist(), cols.tolist()))

    def corners(self) -> np.ndarray:
        """Convex corners of the solid union as a (k, 2) float64 array of world points.

        A grid vertex is a convex corner when exactly one of its four adjacent cells is solid,
        or exactly two diagonal ones are (two blocks touching at a point: both corners stick
        out). Cells outside the map count as empty. Sorted by y, then x.
        """
        padded = np.pad(self.solid, 1, constant_values=False)
        # For vertex (col i, row j): bl/br are the cells below it, tl/tr the cells above.
        bl, br = padded[:-1, :-1], padded[:-1, 1:]
        tl, tr = padded[1:, :-1], padded[1:, 1:]
        count = bl.astype(np.int8) + br + tl + tr
        diagonal = (count == 2) & ((bl & tr) | (br & tl))
        rows, cols = np.nonzero((count == 1) | diagonal)
        xs = np.asarray(_grid_lines(self.solid.shape[1], self.tile_size, self.pixels_per_meter))
        ys = np.asarray(_grid_lines(self.solid.shape[0], self.tile_size, self.pixels_per_meter))
        return np.column_stack([xs[cols], ys[rows]]).astype(np.float64).reshape(-1, 2)


# --------------------------------------------------------------------------------------------
# merging


def merge_tiles(solid: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the solid tiles with few rectangles: ``(col0, row0, col1, row1)``, half-open.

    Horizontal first: each maximal run of solid tiles in a row is one strip; a strip grows
    upward only while the next row has a run with exactly the same columns. So a continuous
    floor or ceiling surface is always the edge of ONE rectangle (no seams for the avatar to
    bump on), the rectangles never overlap, and their union is exactly the solid set.
    Sorted by (row0, col0).
    """
    grid = np.asarray(solid, dtype=bool)
    if grid.ndim != 2:
        raise ValueError(f"solid must be 2-D, got shape {grid.shape}")
    done: list[tuple[int, int, int, int]] = []
    open_rects: dict[tuple[int, int], int] = {}  # (col0, col1) -> row0 of a strip still growing
    for row in range(grid.shape[0]):
        # Run boundaries: where the padded row changes value; pairs of (start, end).
        edges = np.flatnonzero(np.diff(np.concatenate(([False], grid[row], [False])).astype(np.int8)))
        runs = list(zip(edges[0::2].tolist(), edges[1::2].tolist()))
        grown = {}
        for run in runs:
            grown[run] = open_rects.pop(run, row)
        for (c0, c1), r0 in open_rects.items():  # runs that did not continue into this row
            done.append((c0, r0, c1, row))
        open_rects = grown
    for (c0, c1), r0 in open_rects.items():
        done.append((c0, r0, c1, grid.shape[0]))
    done.sort(key=lambda r: (r[1], r[0]))
    return done


# --------------------------------------------------------------------------------------------
# building a Level from a grid (shared by from_grid and load_level)


def _grid_lines(n: int, tile_size: float, ppm: float) -> list:
    """World coordinates (metres) of grid lines 0..n.

    When a tile is a whole number of pixels, line i is computed as ``i * tile_px / ppm``: one
    rounding, so it is the float nearest the true value (15.04, not 15.040000000000001 as
    ``47 * 0.32`` gives). Blocks, tile blocks and corners all use this one function, so a vertex
    shared by several of them is the same float everywhere.
    """
    tile_px = tile_size * ppm
    if abs(tile_px - round(tile_px)) < 1e-9:
        return ((np.arange(n + 1) * float(round(tile_px))) / ppm).tolist()
    return (np.arange(n + 1) * tile_size).tolist()


def _build(path: str, solid: np.ndarray, tile_size: float, ppm: float, spawn: tuple,
           objects: tuple) -> Level:
    """Assemble a Level (shared by Level.from_grid and load_level); checks the spawn."""
    rows, cols = solid.shape
    solid = np.ascontiguousarray(solid, dtype=bool)
    solid.setflags(write=False)  # Level is frozen; keep its grid frozen too
    xs, ys = _grid_lines(cols, tile_size, ppm), _grid_lines(rows, tile_size, ppm)
    problem = _spawn_problem(solid, tile_size, xs[-1], ys[-1], spawn)
    if problem:
        raise LevelError(path, problem)
    blocks = tuple(Block(xs[c0], ys[r0], xs[c1], ys[r1]) for c0, r0, c1, r1 in merge_tiles(solid))
    return Level(path=path, width=xs[-1], height=ys[-1], pixels_per_meter=ppm, tile_size=tile_size,
                 solid=solid, blocks=blocks, spawn=(float(spawn[0]), float(spawn[1])),
                 objects=objects, tile_count=int(np.count_nonzero(solid)))


def _spawn_problem(solid: np.ndarray, ts: float, width: float, height: float, spawn: tuple) -> str:
    """Why the spawn point is unusable, or '' if it is fine."""
    x, y = spawn
    if not (math.isfinite(x) and math.isfinite(y)) or not (0.0 < x < width and 0.0 < y < height):
        return f"spawn ({x:g}, {y:g}) m is outside the map (0..{width:g} x 0..{height:g} m)"
    # The spawn may sit on a solid surface (a point object drawn on the floor's top edge) but not
    # inside the solid: reject it only when every tile touching the point is solid.
    touching = [(r, c) for r in _cells_touching(y / ts) for c in _cells_touching(x / ts)]
    rows, cols = solid.shape
    if all(0 <= r < rows and 0 <= c < cols and solid[r, c] for r, c in touching):
        r, c = touching[0]
        return f"spawn ({x:g}, {y:g}) m is inside a solid tile (row {r} from the bottom, column {c})"
    return ""


def _cells_touching(u: float) -> tuple:
    """Indices of the cells whose closed interval contains coordinate ``u`` (in tiles)."""
    k = round(u)
    if abs(u - k) <= _EDGE_EPS:
        return (k - 1, k)
    return (math.floor(u),)


def _check_size(path: str, cols: int, rows: int) -> None:
    if cols < 1 or rows < 1:
        raise LevelError(path, f"map is empty ({cols}x{rows} tiles)")
    if cols > MAX_MAP_TILES or rows > MAX_MAP_TILES:
        raise LevelError(path, f"map is {cols}x{rows} tiles; the limit is "
                               f"{MAX_MAP_TILES}x{MAX_MAP_TILES}")


def _is_positive_number(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
            and math.isfinite(value) and value > 0)


# --------------------------------------------------------------------------------------------
# loading .tmx


def load_level(path) -> Level:
    """Load a Tiled .tmx map. Raises LevelError (and nothing else) for any unusable input."""
    try:
        name = os.fspath(path)
    except TypeError:
        raise LevelError(repr(path), "not a file path") from None
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    try:
        return _load(name)
    except LevelError:
        raise
    except Exception as exc:  # safety net for the contract: callers catch only LevelError
        raise LevelError(name, f"unexpected {type(exc).__name__} while loading: {exc}") from exc


def _load(path: str) -> Level:
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise LevelError(path, f"cannot read the file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")  # Tiled writes UTF-8; tolerate a byte-order mark
    except UnicodeDecodeError as exc:
        raise LevelError(path, f"not UTF-8 text (bad byte at offset {exc.start})") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise LevelError(path, f"not valid XML ({exc})") from None
    if root.tag != "map":
        raise LevelError(path, f"no <map> element (the root element is <{root.tag}>)")

    orientation = root.get("orientation", "orthogonal")
    if orientation != "orthogonal":
        raise LevelError(path, f"map orientation '{orientation}' is not supported (only orthogonal)")
    if root.get("infinite", "0") not in ("0", ""):
        raise LevelError(path, "infinite maps are not supported (uncheck 'Infinite' in Tiled's "
                               "map properties)")
    cols = _int_attr(path, root, "width", "map")
    rows = _int_attr(path, root, "height", "map")
    _check_size(path, cols, rows)
    tile_w = _int_attr(path, root, "tilewidth", "map")
    tile_h = _int_attr(path, root, "tileheight", "map")
    if tile_w < 1 or tile_h < 1:
        raise LevelError(path, f"map tile size must be positive, got {tile_w}x{tile_h} px")
    if tile_w != tile_h:
        raise LevelError(path, f"tiles must be square, got tilewidth {tile_w} != tileheight {tile_h}")

    props = _properties(path, root, "map")
    ppm = _pixels_per_meter(path, props)
    map_h_px = rows * tile_h

    def to_world(px: float, py: float) -> tuple:
        return px / ppm, (map_h_px - py) / ppm

    solid_top = np.zeros((rows, cols), dtype=bool)  # Tiled order: row 0 is the TOP row
    tile_layers = 0
    raw_objects: list[LevelObject] = []
    for kind, elem, ox, oy in _walk_layers(path, root):
        if kind == "layer":
            tile_layers += 1
            solid_top |= _tile_layer(path, elem, cols, rows, ox, oy)
        else:
            for obj in elem.findall("object"):
                raw_objects.append(_parse_object(path, obj, ox, oy, to_world))
    if tile_layers == 0:
        raise LevelError(path, "map has no tile layer (<layer>)")

    spawns = [o for o in raw_objects if o.name == SPAWN_NAME]
    if not spawns:
        raise LevelError(path, f"no object named '{SPAWN_NAME}' (add one to an object layer)")
    if len(spawns) > 1:
        raise LevelError(path, f"{len(spawns)} objects are named '{SPAWN_NAME}'; exactly one is allowed")
    objects = tuple(o for o in raw_objects if o.name != SPAWN_NAME)
    return _build(path, solid_top[::-1], tile_w / ppm, ppm, (spawns[0].x, spawns[0].y), objects)


def _walk_layers(path: str, parent: ET.Element, ox: float = 0.0, oy: float = 0.0, depth: int = 0):
    """Yield ('layer'|'objectgroup', element, offset_x, offset_y) in document order.

    Group layers are descended into; their pixel offsets add up, as in Tiled.
    """
    if depth > 64:
        raise LevelError(path, "group layers nested more than 64 deep")
    for child in parent:
        if child.tag not in ("layer", "objectgroup", "group"):
            continue  # tilesets, image layers, editor settings: not part of the physics
        where = f"{child.tag} '{child.get('name', '')}'"
        dx = _float_attr(path, child, "offsetx", where, 0.0)
        dy = _float_attr(path, child, "offsety", where, 0.0)
        if child.tag == "group":
            yield from _walk_layers(path, child, ox + dx, oy + dy, depth + 1)
        else:
            yield child.tag, child, ox + dx, oy + dy


def _tile_layer(path: str, layer: ET.Element, cols: int, rows: int, ox: float, oy: float) -> np.ndarray:
    """The layer's non-empty tiles as a bool [rows, cols] array in Tiled (top-down) order."""
    where = f"layer '{layer.get('name', '')}'"
    if ox or oy:
        # A shifted layer's tiles are off the grid; silently snapping them would move the solid.
        raise LevelError(path, f"{where} has a pixel offset ({ox:g}, {oy:g}); tile layers must not be offset")
    lw = _int_attr(path, layer, "width", where, cols)
    lh = _int_attr(path, layer, "height", where, rows)
    if (lw, lh) != (cols, rows):
        raise LevelError(path, f"{where} is {lw}x{lh} tiles but the map is {cols}x{rows}")
    data = layer.find("data")
    if data is None:
        raise LevelError(path, f"{where} has no <data> element")
    gids = _decode_data(path, data, cols * rows, f"{where} data")
    return ((gids & _GID_MASK) != 0).reshape(rows, cols)


def _decode_data(path: str, data: ET.Element, n: int, where: str) -> np.ndarray:
    """Decode a <data> element into ``n`` gids (uint32)."""
    if data.find("chunk") is not None:
        raise LevelError(path, f"{where} is chunked (chunks are for infinite maps, not supported)")
    encoding = data.get("encoding")
    compression = data.get("compression") or None
    if encoding != "base64" and compression is not None:
        raise LevelError(path, f"{where}: compression '{compression}' needs base64 encoding, "
                               f"got encoding '{encoding or 'xml'}'")
    if encoding is None:  # legacy XML format: one <tile gid=".."/> per cell
        values = [t.get("gid", "0") for t in data.findall("tile")]
        gids = _parse_ints(path, values, where, "tile gid")
    elif encoding == "csv":
        text = (data.text or "").strip()
        tokens = text.split(",") if text else []
        if tokens and not tokens[-1].strip():
            tokens.pop()  # tolerate one trailing comma
        gids = _parse_ints(path, tokens, where, "csv value")
    elif encoding == "base64":
        blob = _b64(path, data.text or "", where)
        if compression in ("zlib", "gzip"):
            blob = _inflate(path, blob, 4 * n, where, compression)
        elif compression is not None:
            raise LevelError(path, f"{where}: compression '{compression}' is not supported "
                                   f"(use zlib, gzip or none)")
        if len(blob) != 4 * n:
            raise LevelError(path, f"{where} has {len(blob)} bytes, expected {4 * n} "
                                   f"({n} tiles x 4 bytes)")
        return np.frombuffer(blob, dtype="<u4").astype(np.uint32)
    else:
        raise LevelError(path, f"{where}: unknown encoding '{encoding}' (use csv or base64)")
    if gids.size != n:
        raise LevelError(path, f"{where} has {gids.size} tiles, expected {n}")
    return gids


_DIGITS = re.compile(r"[0-9]+")
_NOT_GID_TEXT = re.compile(r"[^0-9, \t\r\n]")


def _parse_ints(path: str, tokens: list, where: str, what: str) -> np.ndarray:
    """Tokens (digits, possibly padded with whitespace) -> uint32 gids."""
    # Fast path for big maps: numpy parses with int() semantics, which would also accept '+3',
    # '-1', '1_0' or non-ASCII digits, so first rule those characters out in one regex scan.
    gids = None
    if not _NOT_GID_TEXT.search(",".join(tokens)):
        try:
            gids = np.array(tokens, dtype=np.uint64).reshape(-1)
        except (ValueError, OverflowError):
            gids = None  # an empty or '1 2' token, or an absurd number: find it below
    if gids is None:
        for i, tok in enumerate(tokens):
            if not _DIGITS.fullmatch(tok.strip()) or int(tok) > _GID_MAX:
                raise LevelError(path, f"{where}: {what} #{i + 1} is not a 32-bit tile id: "
                                       f"{tok.strip()[:20]!r}")
        gids = np.array([int(t) for t in tokens], dtype=np.uint64)  # not reached: the loop raised
    if gids.size and int(gids.max()) > _GID_MAX:
        i = int(np.argmax(gids))
        raise LevelError(path, f"{where}: {what} #{i + 1} is not a 32-bit tile id: {tokens[i].strip()!r}")
    return gids.astype(np.uint32)


def _b64(path: str, text: str, where: str) -> bytes:
    try:
        return base64.b64decode("".join(text.split()), validate=True)
    except (binascii.Error, ValueError) as exc:
        raise LevelError(path, f"{where}: invalid base64 ({exc})") from None


def _inflate(path: str, blob: bytes, limit: int, where: str, compression: str) -> bytes:
    # wbits 32+15 auto-detects a zlib or gzip header (some exporters mislabel one as the other).
    # max_length bounds the output, so a decompression bomb costs at most ``limit`` bytes.
    dec = zlib.decompressobj(32 + zlib.MAX_WBITS)
    try:
        out = dec.decompress(blob, limit + 1)
    except zlib.error as exc:
        raise LevelError(path, f"{where}: corrupt {compression} data ({exc})") from None
    if len(out) > limit:
        raise LevelError(path, f"{where}: {compression} data decompresses to more than {limit} bytes "
                               f"({limit // 4} tiles x 4 bytes expected)")
    if not dec.eof:
        raise LevelError(path, f"{where}: {compression} data is truncated")
    return out


def _parse_object(path: str, obj: ET.Element, ox: float, oy: float,
                  to_world: Callable[[float, float], tuple]) -> LevelObject:
    name = obj.get("name", "")
    where = f"object '{name}' (id {obj.get('id', '?')})"
    if obj.get("template") is not None:
        # The template file would supply the size and class; guessing without it would be wrong.
        raise LevelError(path, f"{where} uses a template, which is not supported "
                               f"(detach it from the template in Tiled)")
    otype = obj.get("type") or obj.get("class") or ""  # Tiled 1.9 wrote "class"; 1.10 is back to "type"
    x = _float_attr(path, obj, "x", where, 0.0) + ox
    y = _float_attr(path, obj, "y", where, 0.0) + oy
    w = _float_attr(path, obj, "width", where, 0.0)
    h = _float_attr(path, obj, "height", where, 0.0)
    rot = _float_attr(path, obj, "rotation", where, 0.0)
    if w < 0 or h < 0:
        raise LevelError(path, f"{where} has a negative size ({w:g}x{h:g} px)")
    props = _properties(path, obj, where)
    m_per_px = to_world(1.0, 0.0)[0]

    poly = obj.find("polygon")
    shape = "polygon"
    if poly is None:
        poly = obj.find("polyline")
        shape = "polyline"
    if poly is not None:
        # Points are relative to the object's origin and rotate about it (clockwise on screen).
        c, s = math.cos(math.radians(rot)), math.sin(math.radians(rot))
        pts = tuple(to_world(x + px * c - py * s, y + px * s + py * c)
                    for px, py in _points(path, poly.get("points", ""), where))
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        return LevelObject(name, otype, (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2,
                           max(xs) - min(xs), max(ys) - min(ys), props, pts, shape)
    if obj.find("point") is not None:
        px, py = to_world(x, y)
        return LevelObject(name, otype, px, py, 0.0, 0.0, props, (), "point")
    if rot != 0:
        # LevelObject describes axis-aligned boxes; a silently un-rotated box would be wrong.
        raise LevelError(path, f"{where} is rotated ({rot:g} deg); only polyline, polygon and point "
                               f"objects may be rotated")
    if obj.get("gid") is not None:
        shape, top = "tile", y - h  # tile objects are anchored at their bottom-left corner
    else:
        shape = "ellipse" if obj.find("ellipse") is not None else "text" if obj.find("text") is not None else "rect"
        top = y
    cx, cy = to_world(x + w / 2, top + h / 2)
    return LevelObject(name, otype, cx, cy, w * m_per_px, h * m_per_px, props, (), shape)


def _points(path: str, text: str, where: str) -> list:
    pts = []
    for pair in text.split():
        parts = pair.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            px, py = float(parts[0]), float(parts[1])
            if not (math.isfinite(px) and math.isfinite(py)):
                raise ValueError
        except ValueError:
            raise LevelError(path, f"{where}: bad point {pair[:30]!r} in 'points'") from None
        pts.append((px, py))
    if not pts:
        raise LevelError(path, f"{where}: polyline/polygon has no points")
    return pts


def _properties(path: str, elem: ET.Element, where: str, depth: int = 0) -> dict:
    """Custom properties of ``elem`` as a dict with Tiled's types applied."""
    out: dict = {}
    container = elem.find("properties")
    if container is None:
        return out
    for prop in container.findall("property"):
        pname = prop.get("name")
        if pname is None:
            raise LevelError(path, f"{where}: a property has no name")
        ptype = prop.get("type", "string")
        raw = prop.get("value")
        if raw is None:
            raw = prop.text or ""  # multi-line strings are stored as element text
        what = f"{where} property '{pname}'"
        if ptype == "class":
            if depth > 32:
                raise LevelError(path, f"{what}: class properties nested too deep")
            out[pname] = _properties(path, prop, what, depth + 1)
        elif ptype in ("int", "object"):  # an object property holds the target's object id
            if not re.fullmatch(r"[+-]?[0-9]+", raw.strip()):
                raise LevelError(path, f"{what}: expected an integer, got {raw[:30]!r}")
            out[pname] = int(raw)
        elif ptype == "float":
            try:
                out[pname] = float(raw)
            except ValueError:
                raise LevelError(path, f"{what}: expected a number, got {raw[:30]!r}") from None
        elif ptype == "bool":
            if raw not in ("true", "false"):
                raise LevelError(path, f"{what}: expected true or false, got {raw[:30]!r}")
            out[pname] = raw == "true"
        else:  # string, color, file and any newer type: keep the text
            out[pname] = raw
    return out


def _pixels_per_meter(path: str, props: dict) -> float:
    if "pixels_per_meter" not in props:
        raise LevelError(path, "map property 'pixels_per_meter' missing (add a float map property, "
                               "e.g. 50)")
    value = props["pixels_per_meter"]
    if isinstance(value, str):  # Tiled's default property type is string; accept a number in it
        try:
            value = float(value)
        except ValueError:
            pass
    if not _is_positive_number(value):
        raise LevelError(path, f"map property 'pixels_per_meter' must be a finite number > 0, "
                               f"got {props['pixels_per_meter']!r}")
    return float(value)


def _int_attr(path: str, elem: ET.Element, attr: str, where: str, default: int | None = None) -> int:
    raw = elem.get(attr)
    if raw is None:
        if default is None:
            raise LevelError(path, f"{where} attribute '{attr}' missing")
        return default
    if not re.fullmatch(r"[+-]?[0-9]+", raw.strip()):
        raise LevelError(path, f"{where} attribute '{attr}' must be an integer, got {raw[:30]!r}")
    return int(raw)


def _float_attr(path: str, elem: ET.Element, attr: str, where: str, default: float) -> float:
    raw = elem.get(attr)
    if raw is None:
        return default
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise LevelError(path, f"{where} attribute '{attr}' must be a finite number, got {raw[:30]!r}")
    return value
