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

Pivots are Anchors (body + local point) so that later they can ride on moving bodies; today the
corners are the static level's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pymunk

from . import chain_solver
from .base import SOLID_MASK, Anchor, Rope, RopeContext

PIVOT_EPS = 1e-3  # m: pivot offset from the corner, outward along the corner's diagonal
UNWRAP_SIN = 1e-3  # sin of the unwrap hysteresis angle (~0.06 degrees)
MIN_LAST = 0.01  # m: shortest rest length of the moving segment (reel-in clamps here)
EXCLUDE_NEAR = 3 * PIVOT_EPS  # corners this near the sweep's apex are the pivot's own
MAX_WRAPS = 64  # per substep: a guard, a real sweep meets far fewer corners
_SIN_TOL = 1e-9  # "strictly inside" tolerance, as a sine of the angle
_TIE = 1e-9  # corners this close in angle count as one direction: the farthest wins

_DIAGONALS = np.array([(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]) / math.sqrt(2.0)
_SOLID = pymunk.ShapeFilter(mask=SOLID_MASK)


# The moving segment is a one-segment chain: the chain's exact projection and damping serve it.
_project, _damp = chain_solver.project, chain_solver.damp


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
        super().__init__(ctx, anchor, rest_length)
        self.pivots: list[Pivot] = []
        self._last_rest = max(float(rest_length), MIN_LAST)
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])
        av = ctx.avatar.position
        self._a0 = np.array((av.x, av.y))
        self._v_start = None
        # Reeling is spread over the next frame's substeps: a whole frame's change in one
        # substep would kick the avatar radially at (reel speed x substeps) and slacken the rope.
        self._reel_pending = 0.0
        self._reel_steps = 0
        self._solid_dirs: dict[int, np.ndarray] = {}
        self.anchor_force = 0.0
        self.wraps = 0
        self.unwraps = 0
        self.candidates = 0  # corners handed to the wrap test so far (from the index)
        self.sweeps = 0
        self.passes = 0

    # --- geometry -------------------------------------------------------------------
    def _fixed_points(self) -> list[np.ndarray]:
        return [self.anchor.world()] + [p.anchor.world() for p in self.pivots]

    def _fixed_length(self) -> float:
        pts = self._fixed_points()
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

    def _add_pivot(self, q: np.ndarray, corner: int, sign: int) -> None:
        p = self._last_point()
        body = self.ctx.space.static_body
        self.pivots.append(Pivot(Anchor.at(body, q), corner, sign))
        self._last_rest = max(self._last_rest - math.hypot(*(q - p)), MIN_LAST)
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
            self.unwraps += 1
            self.ctx.emit("unwrap", point=[float(q[0]), float(q[1])])
            # Straightening swept the triangle (prev, q, a): wrap anything it passed over.
            self._sweep(q, a)

    # --- stepping -------------------------------------------------------------------
    def pre_substep(self, h: float) -> None:
        v = self.ctx.avatar.velocity
        self._v_start = (v.x, v.y)  # after the avatar's control, as space.step will see it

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
        self._sweep(self._a0.copy(), a1)
        self._unwrap(a1)
        if self._reel_steps > 0:
            d = self._reel_pending / self._reel_steps
            self._last_rest = max(self._last_rest + d, MIN_LAST)
            self._reel_pending -= d
            self._reel_steps -= 1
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
        self.tension = float(lam[0] / (h * h))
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

    def _project(self, h: float, a: np.ndarray, lam: np.ndarray, damp: bool) -> None:
        av = self.ctx.avatar
        last = self._last_anchor()
        q = last.world()
        w0 = 0.0
        body = last.body
        if body.body_type == pymunk.Body.DYNAMIC:
            w0 = 1.0 / body.mass
        va = last.velocity()
        z = np.array((complex(q[0], q[1]), complex(a[0], a[1])))
        v = np.array((complex(va[0], va[1]), complex(av.velocity.x, av.velocity.y)))
        w = np.array((w0, 1.0 / av.mass))
        rest = np.array((self._last_rest,))
        alpha_t = rest / self._stiffness / (h * h)
        iterations = int(self.ctx.params()["physics.iterations"])
        zn, active, self.passes = _project(z, w, rest, alpha_t, lam, iterations,
                                          1e-7 * rest[0], unilateral=True)
        v = v + (zn - z) / h
        if damp and self._damping > 0.0 and active.all():  # a slack rope neither pushes nor damps
            v = _damp(v, zn, w, h * self._damping / rest)
        av.position = (float(zn[1].real), float(zn[1].imag))
        av.velocity = (float(v[1].real), float(v[1].imag))
        dq = zn[0] - z[0]
        if w0 > 0.0:  # a pivot on a dynamic body takes its share as an impulse
            body.apply_impulse_at_world_point((dq.real / (h * w0), dq.imag / (h * w0)), tuple(q))

    # --- control --------------------------------------------------------------------
    @property
    def rest_length(self) -> float:
        return self._fixed_length() + self._last_rest + self._reel_pending

    @property
    def last_rest(self) -> float:
        """Rest length of the moving (elastic) segment, metres (including a reel in progress)."""
        return self._last_rest + self._reel_pending

    def set_rest_length(self, length: float) -> None:
        target = max(float(length) - self._fixed_length(), MIN_LAST)
        self._reel_pending = target - self._last_rest
        self._reel_steps = max(int(self.ctx.params()["physics.substeps"]), 1)

    def apply_params(self, params: Mapping[str, Any]) -> None:
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])

    # --- state ------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        av = self.ctx.avatar.position
        return np.vstack(self._fixed_points() + [np.array((av.x, av.y))])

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
