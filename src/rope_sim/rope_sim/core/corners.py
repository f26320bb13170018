"""A spatial index of the level's convex corners (the straight rope's wrap candidates).

A uniform grid hash, built once: corner i lives in cell ``(floor(x / cell), floor(y / cell))``.
The corners are sorted by cell so that each non-empty cell is one contiguous slice of the
sorted array; a dict maps a cell to its slice. ``query(x0, y0, x1, y1)`` visits only the cells
the box overlaps and then filters exactly, so it returns precisely the corners inside the closed
box. A box covering more cells than there are non-empty cells is answered from the list of
non-empty cells instead (vectorised), so a huge box never loops over empty cells.

``scan=True`` turns the index off: every query returns every corner, unfiltered. The benchmark
compares the two; the rope's own tests (in the swept triangle) make both give the same wraps.

``queries`` and ``candidates`` count the calls and the corners handed out, so tests and
benchmarks can see how much work the wrap code did.
"""
from __future__ import annotations

import math

import numpy as np

from .jit import kernel

__all__ = ["CornerIndex", "warm_up"]

_LOOP_CELLS = 64  # boxes over at most this many cells are answered by dict look-ups
_DENSE_CELLS = 1 << 20  # a cell table up to this size answers queries in the kernel


@kernel
def grid_query(x0: float, y0: float, x1: float, y1: float, cell: float, kx: int, ky: int, nx: int, ny: int,
               starts: np.ndarray, ends: np.ndarray, order: np.ndarray, points: np.ndarray,
               out: np.ndarray) -> int:
    """The corners inside the closed box into ``out``, cell by cell (x-major, as the sorted
    order): their count. The cell table covers keys kx..kx+nx-1, ky..ky+ny-1 (``starts``/``ends``
    of the slices of ``order``, row i·ny + j); a box (or a NaN) outside it finds nothing."""
    if not (x0 <= x1 and y0 <= y1):
        return 0
    fi0, fi1, fj0, fj1 = x0 / cell, x1 / cell, y0 / cell, y1 / cell
    if fi1 < kx or fj1 < ky or fi0 >= kx + nx or fj0 >= ky + ny:
        return 0
    # clamped before the floor: an infinite box edge has no integer cell
    i0 = int(math.floor(max(fi0, float(kx)))) - kx
    i1 = int(math.floor(min(fi1, kx + nx - 0.5))) - kx
    j0 = int(math.floor(max(fj0, float(ky)))) - ky
    j1 = int(math.floor(min(fj1, ky + ny - 0.5))) - ky
    n = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for m in range(starts[c], ends[c]):
                k = order[m]
                px, py = points[k, 0], points[k, 1]
                if px >= x0 and px <= x1 and py >= y0 and py <= y1:
                    out[n] = k
                    n += 1
    return n


class CornerIndex:
    def __init__(self, corners: np.ndarray, cell: float, scan: bool = False):
        pts = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        cell = float(cell)
        if not (math.isfinite(cell) and cell > 0.0):
            raise ValueError(f"cell size must be a finite number > 0, got {cell!r}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("corner coordinates must be finite")
        self.points = pts
        self.cell = cell
        self.scan = bool(scan)
        self.queries = 0
        self.candidates = 0
        self._all = np.arange(len(pts), dtype=np.intp)
        keys = np.floor(pts / cell).astype(np.int64) if len(pts) else np.zeros((0, 2), np.int64)
        order = np.lexsort((keys[:, 1], keys[:, 0])) if len(pts) else self._all
        self._order = order.astype(np.intp)
        sk = keys[order]
        if len(sk):
            new = np.ones(len(sk), dtype=bool)
            new[1:] = np.any(sk[1:] != sk[:-1], axis=1)
            starts = np.flatnonzero(new)
        else:
            starts = np.zeros(0, dtype=np.intp)
        ends = np.append(starts[1:], len(sk)).astype(np.intp)
        self._cell_keys = sk[starts]  # (m, 2) the non-empty cells
        self._starts, self._ends = starts, ends
        self._slices = {(int(k[0]), int(k[1])): (int(s), int(e))
                        for k, s, e in zip(self._cell_keys, starts, ends)}
        self._dense = self._dense_table(sk, starts, ends)
        self._out = np.zeros(len(pts), dtype=np.int64)

    def _dense_table(self, sk: np.ndarray, starts: np.ndarray, ends: np.ndarray):
        """Every cell of the corners' key range as (kx, ky, nx, ny, starts, ends) for the kernel;
        None when the range is too large (corners strewn far apart: the dict look-ups answer)."""
        if not len(sk):
            return None
        lo, hi = sk.min(axis=0), sk.max(axis=0)
        nx, ny = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
        if nx * ny > _DENSE_CELLS:
            return None
        row = (self._cell_keys[:, 0] - lo[0]) * ny + (self._cell_keys[:, 1] - lo[1])
        cs, ce = np.zeros(nx * ny, dtype=np.int64), np.zeros(nx * ny, dtype=np.int64)
        cs[row], ce[row] = starts, ends
        return int(lo[0]), int(lo[1]), nx, ny, cs, ce, self._order.astype(np.int64)

    def __len__(self) -> int:
        return len(self.points)

    def query(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        """Indices (into ``points``) of the corners inside the closed box; all of them if scan."""
        self.queries += 1
        if self.scan:
            self.candidates += len(self._all)
            return self._all
        if x1 < x0 or y1 < y0 or not len(self.points):
            return self._all[:0]
        if self._dense is not None:
            kx, ky, nx, ny, cs, ce, order = self._dense
            n = grid_query(float(x0), float(y0), float(x1), float(y1), self.cell, kx, ky, nx, ny, cs, ce, order,
                           self.points, self._out)
            self.candidates += n
            return self._out[:n].copy()
        c = self.cell
        i0, i1 = math.floor(x0 / c), math.floor(x1 / c)
        j0, j1 = math.floor(y0 / c), math.floor(y1 / c)
        if (i1 - i0 + 1) * (j1 - j0 + 1) <= _LOOP_CELLS:
            parts = []
            get = self._slices.get
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    s = get((i, j))
                    if s is not None:
                        parts.append(self._order[s[0]:s[1]])
            if not parts:
                return self._all[:0]
            idx = np.concatenate(parts) if len(parts) > 1 else parts[0]
        else:
            k = self._cell_keys
            hit = (k[:, 0] >= i0) & (k[:, 0] <= i1) & (k[:, 1] >= j0) & (k[:, 1] <= j1)
            if not hit.any():
                return self._all[:0]
            idx = np.concatenate([self._order[s:e] for s, e in zip(self._starts[hit], self._ends[hit])])
        p = self.points[idx]
        inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        idx = idx[inside]
        self.candidates += len(idx)
        return idx


def warm_up() -> None:
    """Compile, or load from numba's cache, the grid query with the argument types of the rope's calls."""
    CornerIndex(np.array(((0.0, 0.0), (1.0, 1.0))), 0.5).query(0.0, 0.0, 1.0, 1.0)
