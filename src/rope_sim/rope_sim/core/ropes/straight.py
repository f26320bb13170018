"""The straight rope: a massless polyline that wraps around block corners (Worms / Umihara Kawase).

The rope is the polyline anchor -> pivots... -> avatar centre. Every segment but the last is
fixed (it lies between two points fixed to bodies); only the last one, from the last pivot to
the avatar, moves and stretches. Its rest length is the total rest length minus the fixed
segments' lengths, and it is projected exactly each substep by the chain solver (XPBD, one
segment: compliance = rest / EA; EA = 1e8 N makes it practically inextensible).

Wrapping (after every ``space.step``). The moving segment swept the triangle (P, A0, A1): P the
last pivot, A0 the avatar at the previous substep, A1 now. The corner index hands back the
level's convex corners in the triangle's bounding box; of those strictly inside the triangle
the first one met by angle from P->A0 becomes a pivot. The rest of the sweep, the triangle
(new pivot, the crossing point on A0->A1, A1), is searched again, until nothing is left, so a
fast swing wraps every corner it passed. The search only ever looks at the box of the swept
triangle (a grid query), never at the whole level.

Pivots sit EPS outside the corner, along the diagonal pointing away from the solid cell, so no
segment ever grazes a block. Each pivot keeps the side the rope bends to (its winding sign).

Unwrapping: the last pivot goes when the avatar has crossed the line (previous point -> pivot)
to the unwinding side by more than a small angle (hysteresis against chatter); several may go
in one substep. The area the rope swept while straightening, triangle (previous point, old
pivot, avatar), is searched for corners like any sweep.

Per substep, in order: predict the avatar with its new velocity (pymunk moves positions with
the old one), sweep and wrap, unwrap, apply a share of any pending reel, project the elastic
segment (one-sided: a slack rope does not push) with implicit axial damping, then push the
avatar out of any block the projection pulled it into, re-projecting (contact wins) -- each
move of the avatar is swept for corners like the first.

Moving bodies (level objects, see core/objects.py). Pivots are Anchors (body + local point), so a
pivot on a crate, platform or lever rides on it. Besides the level's static corners (the swept
triangle above), the moving boxes wrap the rope by penetration: after the sweep, if the moving
segment (last pivot -> avatar) crosses a moving box (a vectorised separating-axis test against
every box's four world corners of this substep), the rope bends round the box's corner on the
side that deflects it least (the corner of largest angle, seen from the last pivot, on the side
whose largest angle is smaller), repeated up to four times. A substep moves the rope by
millimetres to centimetres, so this is the side the rope came from. Only the moving segment
is tested: a box pushed into an older, fixed segment passes through it (a known limit).

While any fixed point (the anchor or a pivot) is on a non-static body the whole polyline is one
constraint, sum of segment lengths <= total rest length (a frictionless rope sliding over its
pivots): a platform carrying the anchor away pulls the rope over the corners, and the rope's
tension acts on every dynamic body it touches -- the anchor's body along the first segment,
a pivot's body along the bisector of its bend -- each with its effective inverse mass at the
point (coupling.py); the correction goes back to the bodies as position and velocity changes,
so the pull is equal and opposite. With only static fixed points this is exactly the
one-segment solve above (the fixed lengths do not change).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pymunk

from . import chain_solver
from .base import SOLID_MASK, Anchor, Rope, RopeContext
from .coupling import is_dynamic

PIVOT_EPS = 1e-3  # m: pivot offset from the corner, outward along the corner's diagonal
UNWRAP_SIN = 1e-3  # sin of the unwrap hysteresis angle (~0.06 degrees)
MIN_LAST = 0.01  # m: shortest rest length of the moving segment (reel-in clamps here)
EXCLUDE_NEAR = 3 * PIVOT_EPS  # corners this near the sweep's apex are the pivot's own
MAX_WRAPS = 64  # per substep: a guard, a real sweep meets far fewer corners
_SIN_TOL = 1e-9  # "strictly inside" tolerance, as a sine of the angle
_TIE = 1e-9  # corners this close in angle count as one direction: the farthest wins
BOX_TOL = 1e-4  # m: a segment must cross a moving box by more than this to wrap it
BOX_SHRINK = 2e-3  # m: the segment's start is pulled in by this (an anchor lies on a box's face)
MAX_BOX_WRAPS = 4  # per substep
# SHAKE only while the segment turns less than ~2.6 degrees in a substep: its correction is not
# along the segment, so it moves the avatar sideways by up to L·θ²/2, an area the sweep never saw
SHAKE_MIN_COS = 0.999
PINNED_FAST_PATH = True  # the plain-Python projection from a static point (False: numpy's, for tests)

_DIAGONALS = np.array([(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]) / math.sqrt(2.0)
_SOLID = pymunk.ShapeFilter(mask=SOLID_MASK)


# The moving segment is a one-segment chain: the chain's exact projection and damping serve it.
_project, _damp = chain_solver.project, chain_solver.damp


def _closest_pinned(q: complex, a: complex, w1: float, rest: float, alpha_t: float, lam: float,
                    iterations: int, tol: float) -> tuple[complex, bool, int, float]:
    """``chain_solver.project_closest`` for one one-sided segment from a fixed point ``q``.

    Returns (avatar position, active, passes, multiplier).
    """
    active = True
    for passes in range(iterations):
        d = a - q
        length = max(abs(d), 1e-12)
        r = length - rest - alpha_t * lam
        active = r > 0.0 or lam > 0.0
        if not active or abs(r) < tol:
            return a, active, passes, lam
        new = max(lam + r / (w1 + alpha_t), 0.0)
        a -= w1 * (d / length) * (new - lam)
        lam = new
    return a, active, iterations, lam


def _project_pinned(q: complex, a: complex, a_start: complex | None, w1: float, rest: float,
                    alpha_t: float, lam: float, iterations: int, tol: float) -> tuple[complex, bool, int, float]:
    """``chain_solver.project`` (SHAKE, then the closest point) for the common case in plain Python:
    one one-sided segment from a static point ``q`` to the avatar at ``a`` (inverse mass ``w1``),
    which started the substep at ``a_start`` (None: unknown). The same passes and stopping rules
    as the numpy version (a test compares them); two points do not pay for numpy's call overhead.
    Returns (avatar position, active, passes, multiplier).
    """
    if a_start is None:
        return _closest_pinned(q, a, w1, rest, alpha_t, lam, iterations, tol)
    lam0, a0 = lam, a
    d0 = a_start - q
    n0 = d0 / max(abs(d0), 1e-12)
    shake = min(iterations, chain_solver.SHAKE_PASSES)
    last = math.inf
    for passes in range(shake + 1):
        d = a - q
        length = max(abs(d), 1e-12)
        r = length - rest - alpha_t * lam
        if not (r > 0.0 or lam > 0.0):
            return a, False, passes, lam
        worst = abs(r)
        if worst < tol:
            return a, True, passes, lam
        if passes == shake or worst > chain_solver.SHAKE_STALL * last:
            break
        last = worst
        c = (d / length * n0.conjugate()).real
        diag = w1 * c + alpha_t
        if c < SHAKE_MIN_COS or diag <= 0.0:  # the start direction does not fit: closest point
            return _closest_pinned(q, a0, w1, rest, alpha_t, lam0, iterations, tol)
        new = max(lam + r / diag, 0.0)
        a -= w1 * n0 * (new - lam)
        lam = new
    if passes >= iterations:
        return a, True, passes, lam
    # the closest point from SHAKE's iterate, SHAKE's compliance stretch taken into the rest length
    a, active, more, lam_c = _closest_pinned(q, a, w1, rest + alpha_t * lam, alpha_t, 0.0, iterations - passes, tol)
    return a, active, passes + more, lam + lam_c


def _project_grounded(z, w, rest: float, alpha_t: float, lam, iterations: int, tol: float, grip_h2: float):
    """The moving segment while the avatar stands on the ground: its feet hold it sideways.

    The projection moves the avatar after pymunk solved its contacts, so a sideways pull moved
    it by w·λ every substep whatever its footing (dragging a light crate by reeling in, the
    avatar crept 0.18 m at 4 substeps and 0.28 m at 2; the walking control only braked the
    velocity this left). Here the avatar may move only vertically, the other end takes the
    rest, and the result holds if the sideways force stays within the feet's grip: ``grip_h2``
    = grip · h² (N·s², the multiplier's units). Returns (z, active, passes), or None when the
    grip does not hold or there is nothing to move: the usual projection then slides it.
    Scalar Newton on the one multiplier (closest point), in plain Python: two points.
    """
    if grip_h2 <= 0.0:
        return None
    q, a = complex(z[0]), complex(z[1])
    w0, w1 = float(w[0]), float(w[1])
    total = float(lam[0])
    n = 0j
    for passes in range(iterations + 1):
        d = a - q
        length = abs(d)
        if length < 1e-12:
            return None
        n = d / length
        r = length - rest - alpha_t * total
        if r <= 0.0 and total <= 0.0:  # slack: nothing to hold
            return None
        if abs(r) < tol:
            break
        if passes == iterations:  # not converged: the feet's hold is not a solution here
            return None
        k = w0 + w1 * n.imag * n.imag + alpha_t
        if k <= 1e-12 * (w0 + w1):  # a static end and a level rope: the feet cannot take it up
            return None
        new = max(total + r / k, 0.0)
        dl, total = new - total, new
        q += w0 * n * dl
        a -= 1j * w1 * n.imag * dl
    if abs(total * n.real) > grip_h2:
        return None
    lam[0] = total
    return np.array((q, a)), np.ones(1, dtype=bool), passes


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


@dataclass
class Pivot:
    anchor: Anchor
    corner: int  # index into the CornerIndex; -1 when none
    sign: int  # +1: the rope bends counter-clockwise here (avatar left of prev->pivot), -1: clockwise


class StraightRope(Rope):
    kind = "straight"

    def __init__(self, ctx: RopeContext, anchor: Anchor, rest_length: float, params: Mapping[str, Any]):
        super().__init__(ctx, anchor)
        self.pivots: list[Pivot] = []
        self._last_rest = max(float(rest_length), MIN_LAST)
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])
        av = ctx.avatar.position
        self._a0 = np.array((av.x, av.y))
        self._v_start = None
        self._start: np.ndarray | None = None  # avatar at the start of the substep, for SHAKE
        self._solid_dirs: dict[int, np.ndarray] = {}
        self.anchor_force = 0.0
        self.wraps = 0
        self.unwraps = 0
        self.candidates = 0  # corners handed to the wrap test so far (from the index)
        self.sweeps = 0
        self.passes = 0
        self._objects = ctx.objects
        self._fixed_ref = 0.0  # fixed length the moving segment's rest length is measured against
        self._moving = not anchor.is_static  # a fixed point on a non-static body: general solve
        self._body_v0: list = []  # (body, v, w) of dynamic fixed bodies before space.step

    # --- geometry -------------------------------------------------------------------
    def _fixed_points(self) -> list[np.ndarray]:
        return [self.anchor.world()] + [p.anchor.world() for p in self.pivots]

    def _fixed_length(self, pts: list[np.ndarray] | None = None) -> float:
        pts = self._fixed_points() if pts is None else pts
        return float(sum(math.hypot(*(b - a)) for a, b in zip(pts[:-1], pts[1:])))

    def _last_point(self) -> np.ndarray:
        return self.pivots[-1].anchor.world() if self.pivots else self.anchor.world()

    def _last_anchor(self) -> Anchor:
        return self.pivots[-1].anchor if self.pivots else self.anchor

    def _solid_quadrants(self, idx: int, c: np.ndarray) -> np.ndarray:
        """The unit diagonals from corner ``c`` that point into solid cells (cached)."""
        dirs = self._solid_dirs.get(idx)
        if dirs is None:
            cell = getattr(self.ctx.corners, "cell", 0.04)
            probe = min(0.01, 0.25 * cell)
            solid = []
            for d in _DIAGONALS:
                q = self.ctx.space.point_query_nearest(tuple(c + probe * math.sqrt(2.0) * d), 0.0, _SOLID)
                if q is not None and q.distance <= 0.0:
                    solid.append(d)
            dirs = np.array(solid).reshape(-1, 2)
            self._solid_dirs[idx] = dirs
        return dirs

    def _outward(self, idx: int, p: np.ndarray, c: np.ndarray, s: int) -> np.ndarray:
        """Where to push the pivot off the corner: away from the solid cell, to the outer side of the bend."""
        solid = self._solid_quadrants(idx, c)
        if len(solid) == 1:
            return -solid[0]
        u = c - p
        # Two diagonal solid cells touching at a point (or none found): of the open diagonals,
        # the one on the outer side of the bend (opposite to where the rope now goes).
        best, score = None, 0.0
        for d in _DIAGONALS:
            if len(solid) and np.any(np.all(np.isclose(solid, d), axis=1)):
                continue
            sc = -s * _cross(u, d)
            if sc > score:
                best, score = d, sc
        if best is not None:
            return best
        n = math.hypot(*u) or 1.0
        return np.array((s * u[1], -s * u[0])) / n  # perpendicular, outer side

    # --- wrapping -------------------------------------------------------------------
    def _first_corner(self, p: np.ndarray, a0: np.ndarray, a1: np.ndarray, exclude: int):
        """The first corner by angle from p->a0 inside the swept triangle (p, a0, a1), or None."""
        d0, d1 = a0 - p, a1 - p
        area = _cross(d0, d1)
        n0, n1 = math.hypot(*d0), math.hypot(*d1)
        if n0 < 1e-12 or n1 < 1e-12 or abs(area) <= _SIN_TOL * n0 * n1:
            return None
        s = 1 if area > 0 else -1
        index = self.ctx.corners
        if index is None:
            return None
        self.sweeps += 1
        xs = (p[0], a0[0], a1[0])
        ys = (p[1], a0[1], a1[1])
        idx = index.query(min(xs), min(ys), max(xs), max(ys))
        self.candidates += len(idx)
        if not len(idx):
            return None
        c = index.points[idx]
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
            solid = self._solid_quadrants(int(idx[k]), c[k])
            if any(s * _cross(d0, d) > 0.0 for d in solid):
                strict[k] = True
        if not strict.any():
            return None
        cand = np.flatnonzero(strict)
        ang = np.arctan2(np.maximum(side0[cand], 0.0), d0[0] * r[cand, 0] + d0[1] * r[cand, 1])
        near = cand[ang <= ang.min() + _TIE]
        k = int(near[np.argmax(nr[near])])  # collinear corners: the rope leaves at the farthest
        return int(idx[k]), c[k], s

    def _sweep(self, a0: np.ndarray, a1: np.ndarray) -> None:
        """Wrap every corner the moving segment swept over going from a0 to a1."""
        for _ in range(MAX_WRAPS):
            p = self._last_point()
            exclude = self.pivots[-1].corner if self.pivots else -1
            hit = self._first_corner(p, a0, a1, exclude)
            if hit is None:
                return
            idx, c, s = hit
            q = c + PIVOT_EPS * self._outward(idx, p, c, s)
            # Where the line p->c crosses the avatar's path a0->a1: the rest of the sweep starts there.
            u, e = c - p, a1 - a0
            den = _cross(u, e)
            t = _cross(a0 - p, u) / den if abs(den) > 1e-15 else 0.0
            x = a0 + min(max(t, 0.0), 1.0) * e
            self._add_pivot(q, idx, s)
            a0 = x

    def _add_pivot(self, q: np.ndarray, corner: int, sign: int, body: pymunk.Body | None = None) -> None:
        p = self._last_point()
        body = body if body is not None else self.ctx.space.static_body
        self.pivots.append(Pivot(Anchor.at(body, q), corner, sign))
        self._last_rest = max(self._last_rest - math.hypot(*(q - p)), MIN_LAST)
        self._fixed_changed()
        self.wraps += 1
        self.ctx.emit("wrap", point=[float(q[0]), float(q[1])])

    def _unwrap(self, a: np.ndarray) -> None:
        for _ in range(MAX_WRAPS):
            if not self.pivots:
                return
            pv = self.pivots[-1]
            q = pv.anchor.world()
            prev = self.pivots[-2].anchor.world() if len(self.pivots) > 1 else self.anchor.world()
            u, w = q - prev, a - q
            nu, nw = math.hypot(*u), math.hypot(*w)
            if nu < 1e-12 or nw < 1e-9:
                return
            if pv.sign * _cross(u, w) >= -UNWRAP_SIN * nu * nw:
                return
            self.pivots.pop()
            self._last_rest += nu
            self._fixed_changed()
            self.unwraps += 1
            self.ctx.emit("unwrap", point=[float(q[0]), float(q[1])])
            # Straightening swept the triangle (prev, q, a): wrap anything it passed over.
            self._sweep(q, a)

    def _fixed_changed(self) -> None:
        """After a pivot came or went: re-measure what moves and the fixed length."""
        self._moving = not self.anchor.is_static or any(not p.anchor.is_static for p in self.pivots)
        if self._moving:
            self._fixed_ref = self._fixed_length()

    # --- moving boxes ---------------------------------------------------------------
    def _wrap_boxes(self, a: np.ndarray) -> None:
        """Bend the moving segment round any moving box it crosses (see the module docstring)."""
        objs = self._objects
        if objs is None or not objs.boxes:
            return
        bodies, corners = objs.box_geometry()
        for _ in range(MAX_BOX_WRAPS):
            p = self._last_point()
            d = a - p
            length = math.hypot(*d)
            if length < 4 * BOX_SHRINK:
                return
            u = d / length
            ps = p + BOX_SHRINK * u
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
            if not hit.any():
                return
            cand = np.flatnonzero(hit)
            k = int(cand[np.argmin(along[cand].min(axis=1))])  # the box met first from p
            c = corners[k]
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
            if best is None:
                return
            cj = c[best[0]]
            out = cj - c.mean(axis=0)
            q = cj + PIVOT_EPS * out / max(math.hypot(*out), 1e-12)
            if math.hypot(*(q - p)) < EXCLUDE_NEAR:
                return
            sign = 1 if _cross(q - p, a - q) > 0.0 else -1
            self._add_pivot(q, -1, sign, bodies[k])

    # --- stepping -------------------------------------------------------------------
    def pre_substep(self, h: float) -> None:
        v = self.ctx.avatar.velocity
        self._v_start = (v.x, v.y)  # after the avatar's control, as space.step will see it
        if self._moving:
            seen = []
            for an in [self.anchor] + [p.anchor for p in self.pivots]:
                b = an.body
                if is_dynamic(b) and not any(b is s[0] for s in seen):
                    seen.append((b, b.velocity, b.angular_velocity))
            self._body_v0 = seen

    def post_substep(self, h: float) -> None:
        av = self.ctx.avatar
        a1 = np.array((av.position.x, av.position.y))
        # Chipmunk moves positions with the velocity from before the step and adds gravity and
        # contact impulses to the velocity after. The projection needs the position predicted
        # with the new velocity (symplectic Euler, as position-based dynamics assumes);
        # otherwise a damped rope at rest keeps a ghost stretch rate of g·h and the damper
        # carries part of the load.
        if self._v_start is not None:
            v1 = av.velocity
            a1 = a1 + h * (np.array((v1.x, v1.y)) - self._v_start)
            self._v_start = None
        if self._moving:
            self._follow_bodies(h)
        last_before = self._last_anchor()
        self._sweep(self._a0.copy(), a1)
        self._unwrap(a1)
        self._wrap_boxes(a1)
        d = self._reel_share()
        if d is not None:
            self._last_rest = max(self._last_rest + d, MIN_LAST)
        # SHAKE needs the segment's direction at the start of the substep: not known once the
        # segment starts at a new pivot (a wrap or unwrap this substep): closest point then
        self._start = self._a0 if self._last_anchor() is last_before else None
        lam = np.zeros(1)
        self._project(h, a1, lam, damp=True)
        # The projection can pull the avatar into a block it is pressed against (pymunk solved
        # the contacts before the rope). Alternate contact push-out and projection a few times;
        # the contact has the last word, so the avatar never stays inside a block.
        for last_round in (False, False, True):
            before = self._avatar_pos()
            if not self._push_out():
                break
            after = self._avatar_pos()
            self._sweep(before, after)
            self._unwrap(after)
            if not last_round:
                self._project(h, after, lam, damp=False)
        # Tension from the final geometry (T = EA·strain of the elastic segment): the multiplier
        # summed over the push-out rounds overstates it when the avatar is wedged against a block.
        q, av = self._last_point(), self.ctx.avatar.position
        stretch = math.hypot(av.x - q[0], av.y - q[1]) - self._last_rest - self._reel_pending
        self.tension = float(self._stiffness * max(stretch, 0.0) / max(self._last_rest, 1e-9))
        self.anchor_force = self.tension
        self._a0 = self._avatar_pos()

    def _avatar_pos(self) -> np.ndarray:
        p = self.ctx.avatar.position
        return np.array((p.x, p.y))

    def _push_out(self) -> bool:
        """Move the avatar out of static solids it overlaps; drop its velocity into them."""
        av = self.ctx.avatar
        slop = self.ctx.space.collision_slop
        moved = False
        for shape in av.shapes:
            for info in self.ctx.space.shape_query(shape):
                other = info.shape
                if other.body.body_type != pymunk.Body.STATIC or not (other.filter.categories & SOLID_MASK):
                    continue
                pts = info.contact_point_set.points
                if not pts:
                    continue
                depth = max(-pt.distance for pt in pts) - slop
                if depth <= 0.0:
                    continue
                n = info.contact_point_set.normal  # from the avatar into the solid
                p, v = av.position, av.velocity
                av.position = (p.x - n.x * depth, p.y - n.y * depth)
                vn = v.x * n.x + v.y * n.y
                if vn > 0.0:
                    av.velocity = (v.x - vn * n.x, v.y - vn * n.y)
                moved = True
        return moved

    def _follow_bodies(self, h: float) -> None:
        """Moving fixed points: predict the dynamic bodies as the avatar is (symplectic Euler), and
        let the rope slide over its pivots: the moving segment takes up what the fixed ones lost."""
        for body, v0, w0 in self._body_v0:
            v, p = body.velocity, body.position
            body.position = (p.x + h * (v.x - v0.x), p.y + h * (v.y - v0.y))
            body.angle = body.angle + h * (body.angular_velocity - w0)
        self._body_v0 = []
        fixed = self._fixed_length()
        self._last_rest = max(self._last_rest - (fixed - self._fixed_ref), MIN_LAST)
        self._fixed_ref = fixed

    def _project(self, h: float, a: np.ndarray, lam: np.ndarray, damp: bool) -> None:
        if self._moving:
            self._project_general(h, a, lam, damp)
            return
        av = self.ctx.avatar
        last = self._last_anchor()
        q = last.world()
        w0 = 0.0
        body = last.body
        if body.body_type == pymunk.Body.STATIC and PINNED_FAST_PATH:
            self._project_static(h, complex(q[0], q[1]), complex(a[0], a[1]), lam, damp)
            return
        if body.body_type == pymunk.Body.DYNAMIC:
            w0 = 1.0 / body.mass
        va = last.velocity()
        z = np.array((complex(q[0], q[1]), complex(a[0], a[1])))
        v = np.array((complex(va[0], va[1]), complex(av.velocity.x, av.velocity.y)))
        w = np.array((w0, 1.0 / av.mass))
        rest = np.array((self._last_rest,))
        alpha_t = rest / self._stiffness / (h * h)
        iterations = int(self.ctx.params()["physics.iterations"])
        grounded = _project_grounded(z, w, rest[0], alpha_t[0], lam, iterations, 1e-7 * rest[0],
                                     self.ctx.grip() * h * h)
        if grounded is not None:
            zn, active, self.passes = grounded
        else:
            # the correction acts along the segment as it was at the start of the substep (SHAKE)
            start = None if self._start is None else np.array((z[0], complex(self._start[0], self._start[1])))
            zn, active, self.passes = _project(z, w, rest, alpha_t, lam, iterations,
                                              1e-7 * rest[0], unilateral=True, z_start=start,
                                              min_cos=SHAKE_MIN_COS)
        v = v + (zn - z) / h
        if damp and self._damping > 0.0 and active.all():  # a slack rope neither pushes nor damps
            v = _damp(v, zn, w, h * self._damping / rest)
        av.position = (float(zn[1].real), float(zn[1].imag))
        av.velocity = (float(v[1].real), float(v[1].imag))
        dq = zn[0] - z[0]
        if w0 > 0.0:  # a pivot on a dynamic body takes its share as an impulse
            body.apply_impulse_at_world_point((dq.real / (h * w0), dq.imag / (h * w0)), tuple(q))

    def _project_static(self, h: float, q: complex, a: complex, lam: np.ndarray, damp: bool) -> None:
        """``_project`` with the last fixed point on a static body, in plain Python (same results)."""
        av = self.ctx.avatar
        w1 = 1.0 / av.mass
        v1 = complex(av.velocity.x, av.velocity.y)
        rest = self._last_rest
        alpha_t = rest / self._stiffness / (h * h)
        iterations = int(self.ctx.params()["physics.iterations"])
        tol = 1e-7 * rest
        grounded = _project_grounded((q, a), (0.0, w1), rest, alpha_t, lam, iterations, tol, self.ctx.grip() * h * h)
        if grounded is not None:
            zn, act, self.passes = grounded
            an, active = complex(zn[1]), bool(act[0])
        else:
            start = None if self._start is None else complex(self._start[0], self._start[1])
            an, active, self.passes, lam[0] = _project_pinned(q, a, start, w1, rest, alpha_t, float(lam[0]),
                                                              iterations, tol)
        v1 += (an - a) / h
        if damp and self._damping > 0.0 and active:  # a slack rope neither pushes nor damps
            d = an - q
            n = d / max(abs(d), 1e-12)
            b_h = h * self._damping / rest
            mu = (v1 * n.conjugate()).real / (w1 + 1.0 / b_h)  # chain_solver.damp, one segment
            v1 -= w1 * n * mu
        av.position = (an.real, an.imag)
        av.velocity = (v1.real, v1.imag)

    def _project_general(self, h: float, a: np.ndarray, lam: np.ndarray, damp: bool) -> None:
        """The whole polyline as one unilateral constraint, sum of lengths <= rest (module docstring)."""
        av = self.ctx.avatar
        anchors = [self.anchor] + [p.anchor for p in self.pivots]
        bodies: list = []
        owner = np.full(len(anchors), -1, dtype=np.intp)
        for i, an in enumerate(anchors):
            if is_dynamic(an.body):
                for k, b in enumerate(bodies):
                    if b is an.body:
                        owner[i] = k
                        break
                else:
                    owner[i] = len(bodies)
                    bodies.append(an.body)
        fixed = np.array([complex(*an.world()) for an in anchors])
        nb = len(bodies)
        inv_m = np.array([1.0 / b.mass for b in bodies])
        inv_i = np.array([1.0 / b.moment if math.isfinite(b.moment) and b.moment > 0 else 0.0 for b in bodies])
        cog = np.array([complex(*b.local_to_world(b.center_of_gravity)) for b in bodies])
        on = owner >= 0
        r0 = np.zeros(len(anchors), dtype=complex)
        r0[on] = fixed[on] - cog[owner[on]]
        dc = np.zeros(nb, dtype=complex)
        dth = np.zeros(nb)
        w_av = 1.0 / av.mass
        a0 = complex(a[0], a[1])
        z_av = a0
        rest_last = self._last_rest
        total_rest = self._fixed_ref + rest_last
        alpha = rest_last / self._stiffness / (h * h)
        iterations = int(self.ctx.params()["physics.iterations"])
        tol = 1e-7 * rest_last
        self.passes = iterations

        def geometry():
            pts = fixed.copy()
            if nb:
                pts[on] = cog[owner[on]] + dc[owner[on]] + np.exp(1j * dth[owner[on]]) * r0[on]
            z = np.append(pts, z_av)
            d = z[1:] - z[:-1]
            ln = np.maximum(np.abs(d), 1e-12)
            n = d / ln
            g = np.append(0j, n) - np.append(n, 0j)  # dC/dz of every point
            return z, float(ln.sum()), g

        def body_grads(z, g):
            gl = np.zeros(nb, dtype=complex)
            ga = np.zeros(nb)
            if nb:
                r = z[:-1][on] - (cog + dc)[owner[on]]
                np.add.at(gl, owner[on], g[:-1][on])
                np.add.at(ga, owner[on], (r.conj() * g[:-1][on]).imag)  # r × g
            return gl, ga

        # An avatar on the ground first holds its place sideways (see _project_grounded); if
        # its feet cannot take the pull, the solve starts again with the avatar free.
        lam_in = float(lam[0])
        grip_h2 = self.ctx.grip() * h * h
        for hold in ((True, False) if grip_h2 > 0.0 else (False,)):
            lam[0] = lam_in
            dc[:] = 0.0
            dth[:] = 0.0
            z_av = a0
            self.passes = iterations
            active = False
            z, total, g = geometry()
            for passes in range(iterations):
                r = total - total_rest - alpha * lam[0]
                active = r > 0.0 or lam[0] > 0.0
                if not active or abs(r) < tol:
                    self.passes = passes
                    break
                gl, ga = body_grads(z, g)
                move_av = 1j * g[-1].imag if hold else g[-1]  # the avatar's direction of motion
                wsum = w_av * float((g[-1].conj() * move_av).real)
                wsum += float(np.sum(inv_m * np.abs(gl) ** 2 + inv_i * ga ** 2))
                dlam = r / (wsum + alpha)
                new = max(lam[0] + dlam, 0.0)
                dlam = new - lam[0]
                lam[0] = new
                z_av = z_av - w_av * move_av * dlam
                dc -= inv_m * gl * dlam
                dth -= inv_i * ga * dlam
                z, total, g = geometry()
            if not hold or not active:  # (slack: there is nothing to hold)
                break
            if self.passes < iterations and abs(lam[0] * g[-1].real) <= grip_h2:
                break  # the feet hold: keep it
        # Positions and velocities follow the moves (Δv = Δx / h).
        v_av = complex(av.velocity.x, av.velocity.y) + (z_av - a0) / h
        vb = np.array([complex(*b.velocity) for b in bodies]) + dc / h
        wb = np.array([b.angular_velocity for b in bodies]) + dth / h
        if damp and active and self._damping > 0.0:
            gl, ga = body_grads(z, g)
            # The stretch rate of the whole rope, including the points on kinematic bodies.
            vel = np.array([complex(*an.body.velocity_at_world_point((p.real, p.imag)))
                            for an, p in zip(anchors, z[:-1])])
            if nb:
                rr = z[:-1][on] - (cog + dc)[owner[on]]
                vel[on] = vb[owner[on]] + 1j * wb[owner[on]] * rr
            u = float(np.sum((g[:-1].conj() * vel).real)) + float((g[-1].conj() * v_av).real)
            wsum = w_av + float(np.sum(inv_m * np.abs(gl) ** 2 + inv_i * ga ** 2))
            mu = u / (wsum + 1.0 / (h * self._damping / rest_last))
            v_av -= w_av * g[-1] * mu
            vb -= inv_m * gl * mu
            wb -= inv_i * ga * mu
        av.position = (float(z_av.real), float(z_av.imag))
        av.velocity = (float(v_av.real), float(v_av.imag))
        for k, b in enumerate(bodies):
            b.angle = b.angle + float(dth[k])
            c = cog[k] + dc[k]
            off = b.local_to_world(b.center_of_gravity) - b.position  # the cog, rotated
            b.position = (float(c.real) - off.x, float(c.imag) - off.y)
            b.velocity = (float(vb[k].real), float(vb[k].imag))
            b.angular_velocity = float(wb[k])

    # --- control --------------------------------------------------------------------
    @property
    def rest_length(self) -> float:
        return self._fixed_length() + self._last_rest + self._reel_pending

    @property
    def last_rest(self) -> float:
        """Rest length of the moving (elastic) segment, metres (including a reel in progress)."""
        return self._last_rest + self._reel_pending

    def _reel_amount(self, length: float) -> float:
        return max(float(length) - self._fixed_length(), MIN_LAST) - self._last_rest

    def apply_params(self, params: Mapping[str, Any]) -> None:
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])

    # --- state ------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        av = self.ctx.avatar.position
        return np.vstack(self._fixed_points() + [np.array((av.x, av.y))])

    # (the base class's numpy versions of these two cost more than the rope's own step: a few points)
    @property
    def length(self) -> float:
        pts = self._fixed_points()
        av = self.ctx.avatar.position
        return self._fixed_length(pts) + math.hypot(av.x - pts[-1][0], av.y - pts[-1][1])

    def fault(self) -> str | None:
        av = self.ctx.avatar.position
        pts = [(av.x, av.y)] + [(float(p[0]), float(p[1])) for p in self._fixed_points()]
        if not all(math.isfinite(x) and math.isfinite(y) for x, y in pts):
            return "non-finite rope state"
        x0, y0, x1, y1 = self.ctx.bounds
        if any(x < x0 or x > x1 or y < y0 or y > y1 for x, y in pts):
            return "rope left the level"
        return None

    def energy(self, gravity: float) -> float:
        av = self.ctx.avatar.position
        d = math.hypot(av.x - self._last_point()[0], av.y - self._last_point()[1])
        stretch = max(d - self._last_rest, 0.0)
        return 0.5 * self._stiffness / self._last_rest * stretch * stretch

    @property
    def body_count(self) -> int:
        return 0

    @property
    def constraint_count(self) -> int:
        return 1

    def remove(self) -> None:
        # Nothing was added to the space: the pivots are points on existing bodies.
        self.pivots.clear()
