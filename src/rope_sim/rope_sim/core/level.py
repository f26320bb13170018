"""Levels: a solid tile grid, its merged static blocks, the spawn point and the objects.

World frame (REP 103): metres, x right, y up, origin at the bottom-left corner of the map.
The solid grid is stored bottom-up (``solid[0]`` is the bottom row) so that ``solid[row, col]``
is the tile spanning ``[col*ts, (col+1)*ts] x [row*ts, (row+1)*ts]`` in world metres.

Levels come from Tiled maps (:func:`load_level`, read by ``tiled_map.py`` through
pytiled-parser behind the checks of ``tiled_limits.py``) or from a grid
(:meth:`Level.from_grid`). Every problem with the input is reported as a :class:`LevelError`
naming the file and what is wrong with it; nothing else escapes :func:`load_level`.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Sequence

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
        check_size(path, grid.shape[1], grid.shape[0])
        for name, value in (("tile_size", tile_size), ("pixels_per_meter", pixels_per_meter)):
            if not is_positive_number(value):
                raise LevelError(path, f"{name} must be a finite number > 0, got {value!r}")
        try:
            sx, sy = (float(v) for v in spawn)
        except (TypeError, ValueError):
            raise LevelError(path, f"spawn must be an (x, y) pair of numbers, got {spawn!r}") from None
        return build_level(path, grid, float(tile_size), float(pixels_per_meter), (sx, sy), tuple(objects))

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
# building a Level from a grid (shared by from_grid and the Tiled reader)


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


def build_level(path: str, solid: np.ndarray, tile_size: float, ppm: float, spawn: tuple,
           objects: tuple) -> Level:
    """Assemble a Level (shared by Level.from_grid and the Tiled reader); checks the spawn."""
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


def check_size(path: str, cols: int, rows: int, what: str = "map") -> None:
    """A grid of cols x rows tiles must be non-empty and within MAX_MAP_TILES on each side."""
    if cols < 1 or rows < 1:
        raise LevelError(path, f"{what} is empty ({cols}x{rows} tiles)")
    if cols > MAX_MAP_TILES or rows > MAX_MAP_TILES:
        raise LevelError(path, f"{what} is {cols}x{rows} tiles; the limit is {MAX_MAP_TILES}x{MAX_MAP_TILES}")


def is_positive_number(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
            and math.isfinite(value) and value > 0)


# --------------------------------------------------------------------------------------------
# loading


def load_level(path) -> Level:
    """Load a Tiled map (.tmx, or .tmj/.json). Raises LevelError (and nothing else) for any unusable input."""
    try:
        name = os.fspath(path)
    except TypeError:
        raise LevelError(repr(path), "not a file path") from None
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    from .tiled_map import load_tiled  # the Tiled reader builds Levels, so it imports this module

    try:
        return load_tiled(name)
    except LevelError:
        raise
    except Exception as exc:  # safety net for the contract: callers catch only LevelError
        raise LevelError(name, f"unexpected {type(exc).__name__} while loading: {exc}") from exc
