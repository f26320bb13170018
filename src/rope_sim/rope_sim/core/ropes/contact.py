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


CANDIDATE_MARGIN = 1.0  # m: the candidate blocks are found for the points' box grown by this


class BlockSet:
    """Axis-aligned static rectangles as arrays (x0, y0, x1, y1)."""

    def __init__(self, blocks):
        arr = np.array([(b.x0, b.y0, b.x1, b.y1) for b in blocks], dtype=float).reshape(-1, 4)
        self.x0, self.y0, self.x1, self.y1 = arr.T.copy()
        # The blocks near the points, grown by each point's radius, kept while the points stay
        # within a box CANDIDATE_MARGIN larger than theirs: finding them is most of a push-out
        # that moves nothing (a rope moves centimetres a substep).
        self._cand: tuple | None = None

    def near(self, lo_x: float, lo_y: float, hi_x: float, hi_y: float) -> np.ndarray:
        """Indices of the blocks overlapping a box (the rope's bounds)."""
        return np.flatnonzero((self.x0 < hi_x) & (self.x1 > lo_x) & (self.y0 < hi_y) & (self.y1 > lo_y))

    def _candidates(self, count, radius, movable, lo_x, hi_x, lo_y, hi_y) -> tuple:
        rad = np.asarray(radius, dtype=float)
        m = CANDIDATE_MARGIN
        big = float(rad.max())
        idx = self.near(lo_x - m - big, lo_y - m - big, hi_x + m + big, hi_y + m + big)
        grown: tuple = (None,) * 5
        if idx.size:
            r = rad[:, None] if rad.ndim else rad
            grown = (self.x0[idx] - r, self.y0[idx] - r, self.x1[idx] + r, self.y1[idx] + r, movable[:, None])
        self._cand = (radius, movable, count, lo_x - m, hi_x + m, lo_y - m, hi_y + m) + grown
        return self._cand

    def push_out(self, z: np.ndarray, radius, movable: np.ndarray) -> tuple[np.ndarray, bool]:
        """Move every movable point (complex z) out of every block, by the shortest way.

        ``radius``: one for all points or one per point. Returns (z, whether any point moved).
        """
        # bounds of the movable points only: the anchor sits on a block's surface, and counting it
        # would make that block a candidate in every substep
        zm = z[movable]
        if zm.size == 0:
            return z, False
        xr, yi = zm.real, zm.imag
        lo_x, hi_x, lo_y, hi_y = float(xr.min()), float(xr.max()), float(yi.min()), float(yi.max())
        c = self._cand
        if (c is None or c[0] is not radius or c[1] is not movable or len(z) != c[2]
                or not (c[3] <= lo_x and hi_x <= c[4] and c[5] <= lo_y and hi_y <= c[6])):
            c = self._candidates(len(z), radius, movable, lo_x, hi_x, lo_y, hi_y)
        x0, y0, x1, y1, mov = c[7:]
        if x0 is None:
            return z, False
        x = z.real[:, None]
        y = z.imag[:, None]
        inside = (x > x0) & (x < x1) & (y > y0) & (y < y1) & mov
        if not inside.any():
            return z, False
        # Penetration depth towards each of the four faces; leave by the smallest.
        depths = np.stack([x - x0, x1 - x, y - y0, y1 - y])  # (4, points, blocks)
        depths = np.where(inside[None], depths, np.inf)
        face = np.argmin(depths, axis=0)
        d = np.min(depths, axis=0)
        d = np.where(inside, d, 0.0)
        dx = np.where(face == 0, -d, 0.0) + np.where(face == 1, d, 0.0)
        dy = np.where(face == 2, -d, 0.0) + np.where(face == 3, d, 0.0)
        # A point inside two (radius-expanded) blocks takes the larger push on each axis.
        rows = np.arange(len(z))
        mx = dx[rows, np.argmax(np.abs(dx), axis=1)]
        my = dy[rows, np.argmax(np.abs(dy), axis=1)]
        return z + (mx + 1j * my), True
