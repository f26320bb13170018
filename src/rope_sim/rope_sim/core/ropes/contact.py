"""Keeping rope points out of the level's blocks, vectorised over points and blocks.

pymunk resolves the rope points' contacts, but only at velocity level and one
substep late; the exact length projection that follows would then pull a
chain straight through a block it drapes over (the heavy avatar wins). So the
chain alternates its length projection with this position push-out, the
push-out last: points end outside every block (up to their radius), and the
chain conforms to the block over a few substeps.
"""
from __future__ import annotations

import numpy as np

from ..jit import kernel
from .motion_kernels import movable_bounds


CANDIDATE_MARGIN = 1.0  # m: the candidate blocks are found for the points' box grown by this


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

    def near(self, lo_x: float, lo_y: float, hi_x: float, hi_y: float) -> np.ndarray:
        """Indices of the blocks overlapping a box (the rope's bounds)."""
        return np.flatnonzero((self.x0 < hi_x) & (self.x1 > lo_x) & (self.y0 < hi_y) & (self.y1 > lo_y))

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
