"""Keeping rope points out of the level's blocks, vectorised over points and blocks.

pymunk resolves the rope points' contacts, but only at velocity level and one
substep late; the exact length projection that follows would then pull a
chain straight through a block it drapes over (the heavy avatar wins). So the
chain alternates its length projection with this position push-out, the
push-out last: points end outside every block (up to their radius), and the
chain conforms to the block over a few substeps.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from .motion_kernels import movable_bounds


CANDIDATE_MARGIN = 1.0  # m: the candidate blocks are found for the points' box grown by this
GRID_MIN_BLOCKS = 64  # below this many blocks one vectorised scan of them all costs about what the grid does
GRID_CELL = 2.0  # m: the grid's cell: a box the rope or the avatar looks up spans a few
GRID_MAX_CELLS = 1 << 20  # a larger level gets larger cells


class BlockSet:
    """Axis-aligned static rectangles as arrays (x0, y0, x1, y1)."""

    def __init__(self, blocks):
        arr = np.array([(b.x0, b.y0, b.x1, b.y1) for b in blocks], dtype=float).reshape(-1, 4)
        self.rows = arr.T.copy()  # (4, k): x0, y0, x1, y1
        self.x0, self.y0, self.x1, self.y1 = self.rows
        # The blocks near the points, grown by each point's radius, kept while the points stay
        # within a box CANDIDATE_MARGIN larger than theirs: finding them is most of a push-out
        # that moves nothing (a rope moves centimetres a substep).
        self._cand: tuple | None = None
        # a large level's blocks by grid cell, so that a look-up costs what the box holds, not the level
        self._grid = BlockGrid(self.rows) if arr.shape[0] >= GRID_MIN_BLOCKS else None
        self.every = np.arange(arr.shape[0], dtype=np.int64)  # every block's index, for a scan of them all

    def near(self, lo_x: float, lo_y: float, hi_x: float, hi_y: float) -> np.ndarray:
        """Indices of the blocks overlapping a box (the rope's bounds), in ascending order."""
        found = None if self._grid is None else self._grid.near(lo_x, lo_y, hi_x, hi_y)
        if found is None:
            return np.flatnonzero((self.x0 < hi_x) & (self.x1 > lo_x) & (self.y0 < hi_y) & (self.y1 > lo_y))
        return found

    @property
    def grid(self) -> "BlockGrid | None":
        """The blocks by grid cell on a large level, else None (a scan of them all costs less)."""
        return self._grid

    def _candidates(self, count, radius, movable, lo_x, hi_x, lo_y, hi_y) -> tuple:
        rad = np.broadcast_to(np.asarray(radius, dtype=float), (count,))
        m = CANDIDATE_MARGIN
        big = float(rad.max())
        idx = self.near(lo_x - m - big, lo_y - m - big, hi_x + m + big, hi_y + m + big)
        box = np.array((lo_x - m, hi_x + m, lo_y - m, hi_y + m))
        self._cand = (radius, movable, count, *box, idx.astype(np.int64), np.array(rad, dtype=float),
                      np.ascontiguousarray(movable, dtype=bool), box)
        return self._cand

    def candidates(self, count: int, radius, movable) -> tuple | None:
        """(candidate block indices, radii, movable mask, box (lo x, hi x, lo y, hi y)) that
        ``push_out`` would use for these points while they stay in the box, or None when it would
        look the candidates up again (chain_substep's push-out test)."""
        c = self._cand
        if c is None or c[0] is not radius or c[1] is not movable or count != c[2]:
            return None
        return c[7], c[8], c[9], c[10]

    def push_out(self, z: np.ndarray, radius, movable: np.ndarray) -> tuple[np.ndarray, bool]:
        """Move every movable point (complex z) out of every block, by the shortest way.

        ``radius``: one for all points or one per point. Returns (z, whether any point moved).
        """
        # bounds of the movable points only: the anchor sits on a block's surface, and counting it
        # would make that block a candidate in every substep
        good = isinstance(z, np.ndarray) and z.dtype == np.complex128 and z.flags.c_contiguous
        zf = (z if good else np.ascontiguousarray(z, dtype=np.complex128)).view(np.float64)
        mov = movable
        if not (isinstance(mov, np.ndarray) and mov.dtype == np.bool_ and mov.flags.c_contiguous):
            mov = np.ascontiguousarray(movable, dtype=bool)
        count, lo_x, hi_x, lo_y, hi_y = movable_bounds(zf, mov)
        if count == 0:
            return z, False
        c = self._cand
        if (c is None or c[0] is not radius or c[1] is not movable or len(z) != c[2]
                or not (c[3] <= lo_x and hi_x <= c[4] and c[5] <= lo_y and hi_y <= c[6])):
            c = self._candidates(len(z), radius, movable, lo_x, hi_x, lo_y, hi_y)
        idx, rad, mov = c[7:10]
        if idx.size == 0:
            return z, False
        out, touched = push_out_kernel(zf, rad, mov, self.x0, self.y0, self.x1, self.y1, idx)
        return (out.view(np.complex128), True) if touched else (z, False)


class BlockGrid:
    """The blocks (x0, y0, x1, y1 rows) listed by the cells of a uniform grid their bounds overlap.

    A cell's index along x is floor((x - origin) / cell), a monotone function of x, so a block that
    overlaps a box has a cell in the box's range of cells: the cells' blocks include every block
    that overlaps it, and the exact test then leaves exactly those. Cells are stored row by row
    (CSR), so the cells of one row of the box are one slice.
    """

    def __init__(self, rows: np.ndarray, cell: float = GRID_CELL):
        self.rows = rows
        x0, y0, x1, y1 = rows
        self.ox, self.oy = float(x0.min()), float(y0.min())
        span = max(float(x1.max()) - self.ox, float(y1.max()) - self.oy, cell)
        self.cell = max(cell, span / math.sqrt(GRID_MAX_CELLS))
        c = self.cell
        cx0, cx1 = np.floor((x0 - self.ox) / c).astype(np.intp), np.floor((x1 - self.ox) / c).astype(np.intp)
        cy0, cy1 = np.floor((y0 - self.oy) / c).astype(np.intp), np.floor((y1 - self.oy) / c).astype(np.intp)
        self.nx, self.ny = int(cx1.max()) + 1, int(cy1.max()) + 1
        wide = cx1 - cx0 + 1
        counts = wide * (cy1 - cy0 + 1)
        block = np.repeat(np.arange(len(x0), dtype=np.intp), counts)
        k = np.arange(int(counts.sum()), dtype=np.intp) - np.repeat(np.cumsum(counts) - counts, counts)
        cells = (cy0[block] + k // wide[block]) * self.nx + cx0[block] + k % wide[block]
        order = np.lexsort((block, cells))  # by cell, then by block
        self.blocks = block[order]
        self.start = np.searchsorted(cells[order], np.arange(self.nx * self.ny + 1))
        self._seen = np.zeros(len(x0), dtype=np.int64)  # grid_near's marks and scratch
        self._out = np.empty(len(x0), dtype=np.intp)
        self._stamp = 0

    def cells(self, lo_x: float, lo_y: float, hi_x: float, hi_y: float) -> tuple[int, int, int, int] | None:
        """The range of cells (i0, i1, j0, j1, inclusive) a box spans, clipped to the grid (empty
        when i0 > i1 or j0 > j1); None for a box that is not finite (the caller scans instead:
        its comparisons give what they give)."""
        if not (math.isfinite(lo_x) and math.isfinite(lo_y) and math.isfinite(hi_x) and math.isfinite(hi_y)):
            return None
        c = self.cell
        try:
            return (max(math.floor((lo_x - self.ox) / c), 0), min(math.floor((hi_x - self.ox) / c), self.nx - 1),
                    max(math.floor((lo_y - self.oy) / c), 0), min(math.floor((hi_y - self.oy) / c), self.ny - 1))
        except OverflowError:  # (a difference past the largest float)
            return None

    def near(self, lo_x: float, lo_y: float, hi_x: float, hi_y: float) -> np.ndarray | None:
        """BlockSet.near for the blocks this grid was made of, or None (``cells``)."""
        span = self.cells(lo_x, lo_y, hi_x, hi_y)
        if span is None:
            return None
        if span[0] > span[1] or span[2] > span[3]:
            return np.zeros(0, dtype=np.intp)
        self._stamp += 1
        return grid_near(self.rows, self.blocks, self.start, self.nx, *span, lo_x, lo_y, hi_x, hi_y, self._seen,
                         self._stamp, self._out)


@kernel
def grid_near(rows, blocks, start, nx, i0, i1, j0, j1, lo_x, lo_y, hi_x, hi_y, seen, stamp, out):
    """The blocks listed in cells i0..i1 × j0..j1 of a BlockGrid that overlap the box, ascending.
    ``seen`` (one per block) marks the ones tested in this query (``stamp``, new per query);
    ``out`` is scratch of one per block."""
    count = 0
    for j in range(j0, j1 + 1):
        for k in range(start[j * nx + i0], start[j * nx + i1 + 1]):
            b = blocks[k]
            if seen[b] == stamp:
                continue
            seen[b] = stamp
            if rows[0, b] < hi_x and rows[2, b] > lo_x and rows[1, b] < hi_y and rows[3, b] > lo_y:
                out[count] = b
                count += 1
    return np.sort(out[:count])


def warm_up() -> None:
    """Compile, or load from numba's cache, grid_near with the argument types of BlockSet.near's
    calls (only a level of GRID_MIN_BLOCKS blocks or more calls it)."""
    rows = np.array([[0.0, 2.0], [0.0, 0.0], [1.0, 3.0], [1.0, 1.0]])
    BlockGrid(rows).near(0.5, 0.5, 2.5, 0.5)


@kernel
def push_out_kernel(z, rad, movable, x0, y0, x1, y1, idx):
    """BlockSet.push_out's moves for the candidate blocks ``idx`` (z interleaved x, y pairs).

    Each movable point inside a block (grown by the point's radius) leaves it by its nearest face
    (the first of -x, +x, -y, +y on a tie); a point inside several takes, on each axis, the push
    of largest size (the first block's on a tie). Returns (moved positions, whether any moved).
    """
    out = z.copy()
    touched = False
    for i in range(rad.shape[0]):
        if not movable[i]:
            continue
        x, y, r = z[2 * i], z[2 * i + 1], rad[i]
        mx, my = 0.0, 0.0
        for j in idx:
            bx0, by0, bx1, by1 = x0[j] - r, y0[j] - r, x1[j] + r, y1[j] + r
            if not (x > bx0 and x < bx1 and y > by0 and y < by1):
                continue
            touched = True
            face, d = 0, x - bx0
            if bx1 - x < d:
                face, d = 1, bx1 - x
            if y - by0 < d:
                face, d = 2, y - by0
            if by1 - y < d:
                face, d = 3, by1 - y
            dx = -d if face == 0 else (d if face == 1 else 0.0)
            dy = -d if face == 2 else (d if face == 3 else 0.0)
            if abs(dx) > abs(mx):
                mx = dx
            if abs(dy) > abs(my):
                my = dy
        out[2 * i] = x + mx
        out[2 * i + 1] = y + my
    return out, touched
