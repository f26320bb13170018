"""Where the straight rope wraps and unwraps: the geometry of its pivots (rules in straight.py).

A sweep looks for the first of the level's convex corners met by the moving segment; its pivot
goes EPS outside the corner, away from the solid cell. A pivot goes again when the rope has
swung past it to the unwinding side. A moving box the segment crosses is wrapped round the
corner that deflects the rope least. Functions of points only (numpy (2,) arrays; the tests run
every substep, ``CornerFinder.first`` and ``unwound_length``, take floats), but for the corner
finder's cache of which diagonals of a corner are solid (a space query, once a corner) and of
the corners near the last sweep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from ..jit import kernel
from .base import SOLID_MASK, Anchor

PIVOT_EPS = 1e-3  # m: pivot offset from the corner, outward along the corner's diagonal
UNWRAP_SIN = 1e-3  # sin of the unwrap hysteresis angle (~0.06 degrees)
EXCLUDE_NEAR = 3 * PIVOT_EPS  # corners this near the sweep's apex are the pivot's own
MAX_WRAPS = 64  # per substep: a guard, a real sweep meets far fewer corners
_SIN_TOL = 1e-9  # "strictly inside" tolerance, as a sine of the angle
_TIE = 1e-9  # corners this close in angle count as one direction: the farthest wins
BOX_TOL = 1e-4  # m: a segment must cross a moving box by more than this to wrap it
BOX_SHRINK = 2e-3  # m: the segment's start is pulled in by this (an anchor lies on a box's face)
MAX_BOX_WRAPS = 4  # per substep
NEAR_GROW = 1.0  # m: the corner finder keeps the corners of the sweep's box grown by this
NEAR_FEW = 8  # of at most this many kept corners it picks a sweep's own; of more the index does

_DIAGONALS = np.array([(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]) / math.sqrt(2.0)
_SOLID = pymunk.ShapeFilter(mask=SOLID_MASK)


def cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


@dataclass
class Pivot:
    anchor: Anchor
    corner: int  # index into the CornerIndex; -1 when none
    sign: int  # +1: the rope bends counter-clockwise here (avatar left of prev->pivot), -1: clockwise


class CornerFinder:
    """The level's corners (a corners.CornerIndex, or None) as wrap candidates.

    ``sweeps`` and ``candidates`` count the sweeps searched and the corners the index handed
    out, so tests and benchmarks can see how much work the wrap code did.
    """

    def __init__(self, space: pymunk.Space, index):
        self.space = space
        self.index = index
        self._solid_dirs: dict[int, np.ndarray] = {}
        self._near: tuple | None = None  # (x0, y0, x1, y1, [(corner, x, y), ...]): see _query
        self._empty: tuple | None = None  # that box (x0, y0, x1, y1) when it holds no corner
        # the kept box and corners as arrays, for straight_kernels.common_substep (None: none yet)
        self.kept: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.sweeps = 0
        self.candidates = 0

    def solid_quadrants(self, idx: int, c: np.ndarray) -> np.ndarray:
        """The unit diagonals from corner ``c`` that point into solid cells (cached)."""
        dirs = self._solid_dirs.get(idx)
        if dirs is None:
            cell = getattr(self.index, "cell", 0.04)
            probe = min(0.01, 0.25 * cell)
            solid = []
            for d in _DIAGONALS:
                q = self.space.point_query_nearest(tuple(c + probe * math.sqrt(2.0) * d), 0.0, _SOLID)
                if q is not None and q.distance <= 0.0:
                    solid.append(d)
            dirs = np.array(solid).reshape(-1, 2)
            self._solid_dirs[idx] = dirs
        return dirs

    def pivot_point(self, idx: int, p: np.ndarray, c: np.ndarray, s: int) -> np.ndarray:
        """Where the pivot of the rope from ``p`` bending by ``s`` round corner ``c`` goes."""
        return c + PIVOT_EPS * self._outward(idx, p, c, s)

    def _outward(self, idx: int, p: np.ndarray, c: np.ndarray, s: int) -> np.ndarray:
        """Where to push the pivot off the corner: away from the solid cell, to the outer side of the bend."""
        solid = self.solid_quadrants(idx, c)
        if len(solid) == 1:
            return -solid[0]
        u = c - p
        # Two diagonal solid cells touching at a point (or none found): of the open diagonals,
        # the one on the outer side of the bend (opposite to where the rope now goes).
        best, score = None, 0.0
        for d in _DIAGONALS:
            if len(solid) and np.any(np.all(np.isclose(solid, d), axis=1)):
                continue
            sc = -s * cross(u, d)
            if sc > score:
                best, score = d, sc
        if best is not None:
            return best
        n = math.hypot(*u) or 1.0
        return np.array((s * u[1], -s * u[0])) / n  # perpendicular, outer side

    def first(self, px: float, py: float, a0x: float, a0y: float, a1x: float, a1y: float, exclude: int):
        """The first corner by angle from p->a0 inside the swept triangle (p, a0, a1), as
        (corner index, corner, winding sign), or None. Points as floats: numpy's scalars cost
        more than this arithmetic (same IEEE results)."""
        d0x, d0y, d1x, d1y = a0x - px, a0y - py, a1x - px, a1y - py
        area = d0x * d1y - d0y * d1x
        n0, n1 = math.hypot(d0x, d0y), math.hypot(d1x, d1y)
        if n0 < 1e-12 or n1 < 1e-12 or abs(area) <= _SIN_TOL * n0 * n1:
            return None
        s = 1 if area > 0 else -1
        index = self.index
        if index is None:
            return None
        self.sweeps += 1
        x0, y0, x1, y1 = triangle_box(px, py, a0x, a0y, a1x, a1y)
        e = self._empty
        if e is not None and e[0] <= x0 and e[1] <= y0 and x1 <= e[2] and y1 <= e[3]:
            return None  # inside a box known to hold no corner
        idx = self._query(x0, y0, x1, y1)
        if idx is None:
            return None
        self.candidates += len(idx)
        if not len(idx):
            return None
        k = first_by_angle(px, py, a0x, a0y, a1x, a1y, float(s), n0, n1, index.points, idx, exclude)
        if k == EDGE:
            p, a0, a1 = np.array((px, py)), np.array((a0x, a0y)), np.array((a1x, a1y))
            return self._first_on_edge(p, a0, a1, a0 - p, a1 - p, n0, n1, s, idx, exclude)
        if k < 0:
            return None
        i = int(idx[k])
        return i, index.points[i], s

    def _query(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray | None:
        """The corners inside the closed box, as the index's query gives them (same order); None
        when there are none. Consecutive sweeps' boxes overlap almost entirely, and most hold no
        corner: the corners of a box NEAR_GROW larger are kept, and while the sweep's box stays
        inside it they are filtered here (when few) instead of asking the index again."""
        index = self.index
        if index.scan:
            return index.query(x0, y0, x1, y1)
        near = self._near
        if near is None or not (near[0] <= x0 and near[1] <= y0 and x1 <= near[2] and y1 <= near[3]):
            g = NEAR_GROW
            box = (x0 - g, y0 - g, x1 + g, y1 + g)
            got = index.query(*box)
            pts = index.points
            got = np.asarray(got, dtype=np.int64)
            near = self._near = (*box, [(k, x, y) for k, (x, y) in zip(got.tolist(), pts[got].tolist())])
            self._empty = None if len(got) else box
            self.kept = (np.array(box), np.array(got, dtype=np.int64), np.zeros(len(got), dtype=np.int64))
        kept = near[4]
        if not kept:
            return None
        if len(kept) > NEAR_FEW:
            return index.query(x0, y0, x1, y1)
        # the index's own inclusive test, in its order (a box's corners are a sub-list of a larger one's)
        sel = [k for k, x, y in kept if x >= x0 and x <= x1 and y >= y0 and y <= y1]
        return np.array(sel, dtype=np.int64) if sel else None

    def _first_on_edge(self, p, a0, a1, d0, d1, n0, n1, s, idx, exclude):
        """``first`` when a candidate lies on the old segment's line: the solid cells decide."""
        c = self.index.points[idx]
        r = c - p
        nr = np.hypot(r[:, 0], r[:, 1])
        e = a1 - a0
        side0 = s * (d0[0] * r[:, 1] - d0[1] * r[:, 0])  # left of p->a0 (for s = +1)
        side1 = s * (r[:, 0] * d1[1] - r[:, 1] * d1[0])  # right of p->a1
        side2 = s * (e[0] * (c[:, 1] - a0[1]) - e[1] * (c[:, 0] - a0[0]))  # p's side of a0->a1
        tol0 = _SIN_TOL * n0 * nr
        keep = (side1 > _SIN_TOL * n1 * nr) & (side2 > 0.0) & (nr > EXCLUDE_NEAR) & (idx != exclude)
        strict = keep & (side0 > tol0)
        # On the old segment's line exactly (the rope lay along a face): a hit only if the
        # corner's block is on the side the segment now moves into.
        edge = np.flatnonzero(keep & (np.abs(side0) <= tol0))
        for k in edge:
            solid = self.solid_quadrants(int(idx[k]), c[k])
            if any(s * cross(d0, d) > 0.0 for d in solid):
                strict[k] = True
        if not strict.any():
            return None
        cand = np.flatnonzero(strict)
        ang = np.arctan2(np.maximum(side0[cand], 0.0), d0[0] * r[cand, 0] + d0[1] * r[cand, 1])
        near = cand[ang <= ang.min() + _TIE]
        k = int(near[np.argmax(nr[near])])  # collinear corners: the rope leaves at the farthest
        return int(idx[k]), c[k], s


EDGE = -2  # first_by_angle: a candidate on the old segment's line, for the solid cells to decide


@kernel
def triangle_box(px: float, py: float, a0x: float, a0y: float, a1x: float, a1y: float) -> tuple:
    """The bounding box (x0, y0, x1, y1) of the triangle (p, a0, a1), each bound the first of the
    points that reach it (builtin min and max, written out)."""
    x0 = a0x if a0x < px else px
    x0 = a1x if a1x < x0 else x0
    x1 = a0x if a0x > px else px
    x1 = a1x if a1x > x1 else x1
    y0 = a0y if a0y < py else py
    y0 = a1y if a1y < y0 else y0
    y1 = a0y if a0y > py else py
    y1 = a1y if a1y > y1 else y1
    return x0, y0, x1, y1


@kernel
def first_by_angle(px: float, py: float, a0x: float, a0y: float, a1x: float, a1y: float, s: float, n0: float,
                   n1: float, points: np.ndarray, idx: np.ndarray, exclude: int) -> int:
    """Of the candidate corners ``points[idx]``, the position in ``idx`` of the first by angle
    from p->a0 strictly inside the swept triangle (p, a0, a1) winding by ``s``; -1: none; EDGE:
    one lies on the line p->a0 exactly (CornerFinder decides that with the solid cells)."""
    d0x, d0y, d1x, d1y = a0x - px, a0y - py, a1x - px, a1y - py
    ex, ey = a1x - a0x, a1y - a0y
    best_ang = np.inf
    hits = 0
    for m in range(len(idx)):
        cx, cy = points[idx[m], 0], points[idx[m], 1]
        rx, ry = cx - px, cy - py
        nr = np.hypot(rx, ry)
        side0 = s * (d0x * ry - d0y * rx)  # left of p->a0 (for s = +1)
        side1 = s * (rx * d1y - ry * d1x)  # right of p->a1
        side2 = s * (ex * (cy - a0y) - ey * (cx - a0x))  # p's side of a0->a1
        tol0 = _SIN_TOL * n0 * nr
        if not (side1 > _SIN_TOL * n1 * nr and side2 > 0.0 and nr > EXCLUDE_NEAR and idx[m] != exclude):
            continue
        if abs(side0) <= tol0:
            return EDGE
        if side0 > tol0:
            hits += 1
            best_ang = min(best_ang, np.arctan2(max(side0, 0.0), d0x * rx + d0y * ry))
    if hits == 0:
        return -1
    # corners within _TIE of the first angle are one direction: the rope leaves at the farthest
    best, best_nr = -1, -1.0
    for m in range(len(idx)):
        cx, cy = points[idx[m], 0], points[idx[m], 1]
        rx, ry = cx - px, cy - py
        nr = np.hypot(rx, ry)
        side0 = s * (d0x * ry - d0y * rx)
        side1 = s * (rx * d1y - ry * d1x)
        side2 = s * (ex * (cy - a0y) - ey * (cx - a0x))
        if not (side1 > _SIN_TOL * n1 * nr and side2 > 0.0 and nr > EXCLUDE_NEAR and idx[m] != exclude
                and side0 > _SIN_TOL * n0 * nr):
            continue
        if np.arctan2(max(side0, 0.0), d0x * rx + d0y * ry) <= best_ang + _TIE and nr > best_nr:
            best, best_nr = m, nr
    return best


def warm_up() -> None:
    """Compile, or load from numba's cache, the wrap kernel with the argument types of the rope's calls."""
    first_by_angle(0.0, 1.0, -1.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, np.array(((0.0, 0.5),)), np.zeros(1, np.int64), -1)


def sweep_rest(p: np.ndarray, c: np.ndarray, a0: np.ndarray, a1: np.ndarray) -> np.ndarray:
    """Where the line p->c crosses the avatar's path a0->a1: the rest of the sweep starts there."""
    u, e = c - p, a1 - a0
    den = cross(u, e)
    t = cross(a0 - p, u) / den if abs(den) > 1e-15 else 0.0
    return a0 + min(max(t, 0.0), 1.0) * e


def unwound_length(px: float, py: float, qx: float, qy: float, ax: float, ay: float,
                   sign: int) -> float | None:
    """The length of the fixed segment prev (px, py) -> q when the rope from pivot ``q``
    (bending by ``sign``) to the avatar at ``a`` has swung past the line prev->q to the
    unwinding side by more than the hysteresis angle; None while the pivot holds."""
    ux, uy, wx, wy = qx - px, qy - py, ax - qx, ay - qy
    nu, nw = math.hypot(ux, uy), math.hypot(wx, wy)
    if nu < 1e-12 or nw < 1e-9:
        return None
    if sign * (ux * wy - uy * wx) >= -UNWRAP_SIN * nu * nw:
        return None
    return nu


def box_pivot(p: np.ndarray, a: np.ndarray, corners: np.ndarray):
    """The pivot where the segment p->a bends round the first moving box it crosses, as
    (box index, pivot point, winding sign), or None. ``corners``: (k, 4, 2), every box's
    world corners in order round the box."""
    d = a - p
    length = math.hypot(*d)
    if length < 4 * BOX_SHRINK:
        return None
    u = d / length
    ps = p + BOX_SHRINK * u
    hit, along = _boxes_crossed(ps, a, u, length, corners)
    if not hit.any():
        return None
    cand = np.flatnonzero(hit)
    k = int(cand[np.argmin(along[cand].min(axis=1))])  # the box met first from p
    c = corners[k]
    j = _least_deflecting_corner(p, u, c)
    if j is None:
        return None
    cj = c[j]
    out = cj - c.mean(axis=0)
    q = cj + PIVOT_EPS * out / max(math.hypot(*out), 1e-12)
    if math.hypot(*(q - p)) < EXCLUDE_NEAR:
        return None
    sign = 1 if cross(q - p, a - q) > 0.0 else -1
    return k, q, sign


def _boxes_crossed(ps, a, u, length, corners):
    """Which boxes the segment ps->a (direction ``u``) crosses, by separating axes: the
    segment's own normal and direction, then each box's two axes. Also returns every corner's
    distance along the segment."""
    rel = corners - ps  # (k, 4, 2)
    side = u[0] * rel[..., 1] - u[1] * rel[..., 0]  # signed distance from the line
    along = rel[..., 0] * u[0] + rel[..., 1] * u[1]
    hit = (side.max(axis=1) > BOX_TOL) & (side.min(axis=1) < -BOX_TOL)
    hit &= (along.max(axis=1) > BOX_TOL) & (along.min(axis=1) < length - BOX_SHRINK - BOX_TOL)
    for e in ((1, 0), (3, 0)):  # the box's own two axes
        ax = corners[:, e[0]] - corners[:, e[1]]
        ax = ax / np.maximum(np.hypot(ax[:, 0], ax[:, 1]), 1e-12)[:, None]
        cp = np.einsum("kcj,kj->kc", corners, ax)
        s0, s1 = ps @ ax.T, a @ ax.T
        hit &= (np.maximum(s0, s1) > cp.min(axis=1) + BOX_TOL) & (np.minimum(s0, s1) < cp.max(axis=1) - BOX_TOL)
    return hit, along


def _least_deflecting_corner(p, u, c) -> int | None:
    """Of a box's corners ``c`` (4, 2), the one the rope from ``p`` along ``u`` bends round: on
    each side the corner of largest angle seen from p, and of the two sides the smaller angle."""
    r = c - p
    cr = u[0] * r[:, 1] - u[1] * r[:, 0]
    ang = np.arctan2(np.abs(cr), r @ u)
    best = None
    for sgn in (1.0, -1.0):
        on = sgn * cr > 0.0
        if on.any():
            j = int(np.flatnonzero(on)[np.argmax(ang[on])])
            if best is None or ang[j] < best[1]:
                best = (j, ang[j])
    return None if best is None else best[0]
