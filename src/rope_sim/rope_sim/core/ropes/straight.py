"""The straight rope: a massless polyline that wraps around block corners (Worms / Umihara Kawase).

The rope is the polyline anchor -> pivots... -> avatar centre. Every segment but the last is
fixed (it lies between two points fixed to bodies); only the last one, from the last pivot to
the avatar, moves and stretches. Its rest length is the total rest length minus the fixed
segments' lengths. The rope slides freely round its pivots, so its stretch spreads evenly over
the whole rope: the moving segment's stiffness is EA / (the whole rest length) (``_span``), and
a wrap or an unwrap leaves the tension as it was. In the air, from a static point, it is an
elastic pendulum, integrated in micro-steps that follow its axial vibration, wraps and unwraps
located inside the integration (``_fly``, elastic_kernels.py), and so it is from an anchor on a
kinematic body without pivots, in the anchor's frame (``_fly_carried``); otherwise (on the
ground, reeling, other moving fixed points, a segment too stiff to follow) it is projected
exactly by the chain solver
(XPBD, one segment: compliance = span / EA). EA = 1e8 N makes it practically inextensible.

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
segment (one-sided: a slack rope does not push) with implicit axial damping -- or, in the air,
all of that as one integration from the substep's start, the sweep's and the unwrap's findings
its events -- then push the avatar out of any block the rope pulled it into, re-projecting
(contact wins); each move of the avatar is swept for corners like the first.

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

A usual substep (static fixed points, in the air, nothing reeled, no moving box, no wrap and no
unwrap: almost all of them) runs the sweep, the unwrap test and the projection as one kernel
(straight_kernels.py), which hands anything else back to the steps above unchanged.

This file keeps the rope's state and its hooks; the wrap geometry is in wrap.py, the
projections in projection.py, the avatar's push-out from blocks in avatar_contact.py, the usual
substep's kernel in straight_kernels.py; the avatar's position and velocity pass as floats
through body_io.py.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import pymunk

from ..jit import direct
from . import chain_solver
from .avatar_contact import AvatarPushOut
from .base import Anchor, Rope, RopeContext
from .body_io import get_mass, get_position, get_velocity, set_position, set_velocity
from .coupling import inverse_moment, is_dynamic
from .elastic_kernels import NO_EVENT, in_free_fall, integrate_pinned, micro_steps, multiplier
from .projection import (SHAKE_MIN_COS, damp_general, project_general, project_grounded,
                         project_pinned, rigids)
from .straight_kernels import common_substep
from .wrap import (MAX_BOX_WRAPS, MAX_WRAPS, UNWRAP_SIN, CornerFinder, Pivot, box_pivot, sweep_rest,
                   unwound_length)

MIN_LAST = 0.01  # m: shortest rest length of the moving segment (reel-in clamps here)

__all__ = ["MIN_LAST", "Pivot", "StraightRope"]

# common_substep's corner arguments for a level without corners
_NO_CORNERS = (np.zeros(4), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)))


def _dynamic_bodies(anchors: list[Anchor]) -> tuple[list[pymunk.Body], np.ndarray]:
    """The dynamic bodies under the fixed points, each once, and which one carries each point
    (-1: none)."""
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
    return bodies, owner


class StraightRope(Rope):
    kind = "straight"

    def __init__(self, ctx: RopeContext, anchor: Anchor, rest_length: float, params: Mapping[str, Any]):
        super().__init__(ctx, anchor)
        self.pivots: list[Pivot] = []
        self._last_rest = max(float(rest_length), MIN_LAST)
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])
        self._iterations = int(params["physics.iterations"])
        av = ctx.avatar.position
        self._a0 = complex(av.x, av.y)  # the avatar at the end of the last substep (x + iy: see post_substep)
        self._v_start = None
        self._v0: complex | None = None  # _v_start as x + iy during post_substep: the free flight's start
        self._project_next = False  # the next substep is projected, not flown (a live stiffness change)
        self._g = complex(*ctx.space.gravity)  # what free fall adds (World sets it before apply_params)
        self._start: complex | None = None  # avatar at the start of the substep, for SHAKE
        self._corners = CornerFinder(ctx.space, ctx.corners)
        self.anchor_force = 0.0
        self.wraps = 0
        self.unwraps = 0
        self.passes = 0
        self._objects = ctx.objects
        self._fixed_ref = 0.0  # fixed length the moving segment's rest length is measured against
        self._moving = not anchor.is_static  # a fixed point on a non-static body: general solve
        self._body_v0: list = []  # (body, v, w) of dynamic fixed bodies before space.step
        self._blocks = AvatarPushOut(ctx)
        self._handle = ctx.avatar._body  # the avatar's native handle, for body_io
        self._fast: tuple | None = None  # _common_substep's arguments that change only with the pivots
        self._fixed_static: float | None = None  # _fixed_length() while the fixed points are static

    @property
    def sweeps(self) -> int:
        """Sweeps searched for corners so far."""
        return self._corners.sweeps

    @property
    def candidates(self) -> int:
        """Corners handed to the wrap test so far (from the index)."""
        return self._corners.candidates

    # --- fixed points ---------------------------------------------------------------
    def _fixed_anchors(self) -> list[Anchor]:
        return [self.anchor] + [p.anchor for p in self.pivots]

    def _fixed_points(self) -> list[tuple[float, float]]:
        return [self.anchor.xy()] + [p.anchor.xy() for p in self.pivots]

    def _fixed_length(self, pts: list[tuple[float, float]] | None = None) -> float:
        if pts is None:
            if self._fixed_static is not None:  # static fixed points: measured once per set of pivots
                return self._fixed_static
            pts = self._fixed_points()
            if not self._moving:
                self._fixed_static = self._measure(pts)
                return self._fixed_static
        return self._measure(pts)

    @staticmethod
    def _measure(pts: list[tuple[float, float]]) -> float:
        return float(sum(math.hypot(bx - ax, by - ay) for (ax, ay), (bx, by) in zip(pts[:-1], pts[1:])))

    def _last_point(self) -> np.ndarray:
        return self.pivots[-1].anchor.world() if self.pivots else self.anchor.world()

    def _last_xy(self) -> tuple[float, float]:
        return self.pivots[-1].anchor.xy() if self.pivots else self.anchor.xy()

    def _last_anchor(self) -> Anchor:
        return self.pivots[-1].anchor if self.pivots else self.anchor

    def _fixed_changed(self) -> None:
        """After a pivot came or went: re-measure what moves and the fixed length."""
        self._moving = not self.anchor.is_static or any(not p.anchor.is_static for p in self.pivots)
        self._fast = self._fixed_static = None
        if self._moving:
            self._fixed_ref = self._fixed_length()

    # --- wrapping (geometry in wrap.py) -----------------------------------------------
    def _sweep(self, a0x: float, a0y: float, a1x: float, a1y: float) -> None:
        """Wrap every corner the moving segment swept over going from a0 to a1."""
        first, pivots = self._corners.first, self.pivots
        for _ in range(MAX_WRAPS):
            if pivots:
                (px, py), exclude = pivots[-1].anchor.xy(), pivots[-1].corner
            else:
                (px, py), exclude = self.anchor.xy(), -1
            hit = first(px, py, a0x, a0y, a1x, a1y, exclude)
            if hit is None:
                return
            idx, c, s = hit
            p = np.array((px, py))
            q = self._corners.pivot_point(idx, p, c, s)
            rest_from = sweep_rest(p, c, np.array((a0x, a0y)), np.array((a1x, a1y)))
            self._add_pivot(q, idx, s)
            a0x, a0y = float(rest_from[0]), float(rest_from[1])

    def _add_pivot(self, q: np.ndarray, corner: int, sign: int, body: pymunk.Body | None = None) -> None:
        p = self._last_point()
        body = body if body is not None else self.ctx.space.static_body
        self.pivots.append(Pivot(Anchor.at(body, q), corner, sign))
        self._last_rest = max(self._last_rest - math.hypot(*(q - p)), MIN_LAST)
        self._fixed_changed()
        self.wraps += 1
        self.ctx.emit("wrap", point=[float(q[0]), float(q[1])])

    def _unwrap(self, ax: float, ay: float) -> None:
        for _ in range(MAX_WRAPS):
            if not self.pivots:
                return
            pv = self.pivots[-1]
            qx, qy = pv.anchor.xy()
            px, py = self.pivots[-2].anchor.xy() if len(self.pivots) > 1 else self.anchor.xy()
            freed = unwound_length(px, py, qx, qy, ax, ay, pv.sign)
            if freed is None:
                return
            self._drop_pivot(freed, qx, qy, ax, ay)

    def _drop_pivot(self, freed: float, qx: float, qy: float, ax: float, ay: float) -> None:
        """Unwrap the last pivot (at q), its fixed segment's ``freed`` length back to the moving one,
        the avatar at a."""
        self.pivots.pop()
        self._last_rest += freed
        self._fixed_changed()
        self.unwraps += 1
        self.ctx.emit("unwrap", point=[qx, qy])
        # Straightening swept the triangle (prev, q, a): wrap anything it passed over.
        self._sweep(qx, qy, ax, ay)

    def _wrap_boxes(self, ax: float, ay: float) -> None:
        """Bend the moving segment round any moving box it crosses (see the module docstring)."""
        objs = self._objects
        if objs is None or not objs.boxes:
            return
        bodies, corners = objs.box_geometry()
        a = np.array((ax, ay))
        for _ in range(MAX_BOX_WRAPS):
            hit = box_pivot(self._last_point(), a, corners)
            if hit is None:
                return
            k, q, sign = hit
            self._add_pivot(q, -1, sign, bodies[k])

    # --- stepping -------------------------------------------------------------------
    def pre_substep(self, h: float) -> None:
        self._v_start = get_velocity(self._handle)  # (a copy) after the avatar's control, as space.step will see it
        if self._moving:
            seen = []
            for an in self._fixed_anchors():
                b = an.body
                if is_dynamic(b) and not any(b is s[0] for s in seen):
                    seen.append((b, b.velocity, b.angular_velocity))
            self._body_v0 = seen

    def post_substep(self, h: float) -> None:
        # The avatar's state as floats, through body_io: pymunk's properties cost more than the
        # rest of a common substep's arithmetic. Points are (x, y) floats on this path.
        handle = self._handle
        pos, vel = get_position(handle), get_velocity(handle)
        ax, ay = pos.x, pos.y
        # Chipmunk moves positions with the velocity from before the step and adds gravity and
        # contact impulses to the velocity after. The projection needs the position predicted
        # with the new velocity (symplectic Euler, as position-based dynamics assumes);
        # otherwise a damped rope at rest keeps a ghost stretch rate of g·h and the damper
        # carries part of the load.
        v0 = self._v_start
        if v0 is not None:
            ax += h * (vel.x - v0.x)
            ay += h * (vel.y - v0.y)
            self._v_start = None
            self._v0 = complex(v0.x, v0.y)
        v1 = complex(vel.x, vel.y)
        done = self._common_substep(h, ax, ay, v1)
        if done is None:
            # the multiplier, in place: a list on the scalar paths, the numpy solver's array on its own
            lam = [0.0] if self.ctx.options.pinned_fast_path else np.zeros(1)
            self._substep_steps(h, ax, ay, v1, lam)
            pos = get_position(handle)
            ax, ay = pos.x, pos.y
        else:
            an, lam0, q = done
            ax, ay = an.real, an.imag
        c = self._blocks.clear  # (near()'s first test: in the air the contact rounds have nothing to do)
        if c is None or not (c[0] < ax < c[2] and c[1] < ay < c[3]):
            ax, ay = self._contact_rounds(h, lam if done is None else [lam0])
            done = None  # (a push-out may have wrapped a corner)
        # Tension from the final geometry (T = EA·strain of the elastic segment): the multiplier
        # summed over the push-out rounds overstates it when the avatar is wedged against a block.
        # (conditionals, not max(): the same values, -0.0 and NaN included, without the calls)
        if done is None:
            qx, qy = self._last_xy()
            self._a0 = complex(ax, ay)
        else:
            qx, qy = q
            self._a0 = an
        span = self._span()
        stretch = math.hypot(ax - qx, ay - qy) - self._last_rest - self._reel_pending
        self.tension = self.anchor_force = float(self._stiffness * (0.0 if stretch < 0.0 else stretch)
                                                 / (1e-9 if span < 1e-9 else span))
        self._v0 = None
        self._project_next = False

    def _substep_steps(self, h: float, ax: float, ay: float, v1: complex, lam) -> None:
        """Fly (``_fly``), or sweep, unwrap, wrap moving boxes, reel and project, the avatar
        predicted at (ax, ay) with velocity ``v1``."""
        if self._moving:
            self._follow_bodies(h)
        elif self._flies(h, ax, ay, v1):
            self._fly(h, ax, ay, v1, lam)
            return
        pivots = self.pivots
        last_before = pivots[-1] if pivots else None
        reeling = self._reel_steps > 0  # (before this substep's share: the last one counts it down to 0)
        a0 = self._a0
        self._sweep(a0.real, a0.imag, ax, ay)
        if pivots:
            self._unwrap(ax, ay)
        if self._objects is not None:
            self._wrap_boxes(ax, ay)
        if self._reel_steps > 0:
            self._last_rest = max(self._last_rest + self._reel_share(), MIN_LAST)
        # SHAKE needs the segment's direction at the start of the substep: not known once the
        # segment starts at a new pivot (a wrap or unwrap this substep): closest point then
        self._start = a0 if (pivots[-1] if pivots else None) is last_before else None
        if self._moving and not reeling and self._carried_flies(h, ax, ay, v1):
            self._fly_carried(h, ax, ay, v1, lam)
        elif self.ctx.options.pinned_fast_path and not self._moving:
            qx, qy = pivots[-1].anchor.xy() if pivots else self.anchor.xy()
            self._project_static(h, complex(qx, qy), complex(ax, ay), lam, True, v1)
        else:
            self._project(h, ax, ay, lam, damp=True)

    def _flies(self, h: float, ax: float, ay: float, v1: complex) -> bool:
        """Whether this substep is integrated (elastic_kernels.py): static fixed points (the
        caller's), nothing to reel, and ``_in_the_air``. (common_substep decides the same.)"""
        return self._reel_steps == 0 and self._in_the_air(h, ax, ay, v1)

    def _carried_flies(self, h: float, ax: float, ay: float, v1: complex) -> bool:
        """Whether this substep of a rope on a moving anchor is integrated in the anchor's frame
        (``_fly_carried``): no pivots, the anchor on a kinematic body (a platform, which moves
        at the velocity pymunk was given for the substep), and ``_in_the_air`` (the caller checks
        that nothing is being reeled). A dynamic anchor, which the rope itself moves, or pivots
        are projected."""
        if self.pivots or self.anchor.body.body_type != pymunk.Body.KINEMATIC:
            return False
        return self._in_the_air(h, ax, ay, v1)

    def _in_the_air(self, h: float, ax: float, ay: float, v1: complex) -> bool:
        """The flight's conditions of the avatar, predicted at (ax, ay) with velocity ``v1``: the
        feet not holding, no live stiffness change, its start velocity known, no static block
        within its reach, pymunk's substep free fall from where the last one left it
        (elastic_kernels.in_free_fall), and a segment whose vibration elastic_kernels.micro_steps
        can follow."""
        v0 = self._v0
        if (v0 is None or not self.ctx.options.free_flight or self._project_next
                or self.ctx.grip() * h * h > 0.0 or self._blocks.near(ax, ay)
                or not direct(in_free_fall)(complex(ax, ay), v1, v0, h, self._a0, self._g)):
            return False
        return direct(micro_steps)(1.0 / get_mass(self._handle), self._span(), self._stiffness, self._damping,
                                   h) > 0

    def _fly_carried(self, h: float, ax: float, ay: float, v1: complex, lam) -> None:
        """The substep integrated as ``_fly`` does, in the frame of an anchor moving at a constant
        velocity u over the substep (Galilean: the same elastic pendulum there), the avatar
        predicted at (ax, ay) with velocity ``v1``. The sweep, the unwrap test and the moving
        boxes were asked already (``_substep_steps``) and left no pivot."""
        handle = self._handle
        w1 = 1.0 / get_mass(handle)
        qx, qy = self.anchor.xy()
        uv = self.anchor.velocity()
        u = complex(uv[0], uv[1])
        q = complex(qx, qy)  # where the anchor ends the substep; it started at q - h·u
        v0 = self._v0
        f = (v1 - v0) / h
        rel = complex(ax, ay) - h * v1 - (q - h * u)  # the avatar's start, from the anchor's
        span = self._span()
        n = direct(micro_steps)(w1, span, self._stiffness, self._damping, h)
        x, v, done, _ = direct(integrate_pinned)(0j, rel, v0 - u, f, w1, self._last_rest, span, self._stiffness,
                                                 self._damping, h / n, n, NO_EVENT)
        x, v = x + q, v + u
        self.passes = done
        set_position(handle, (x.real, x.imag))
        set_velocity(handle, (v.real, v.imag))
        if self._objects is not None:
            self._wrap_boxes(x.real, x.imag)
            if self.pivots:  # bent round a moving box where the flight ended: projected, as _fly does
                self._start = None
                self._project(h, x.real, x.imag, lam, damp=True)
                return
        lam[0] = direct(multiplier)(q, x, self._last_rest, span, self._stiffness, h)  # (the contact rounds' start)

    def _fly(self, h: float, ax: float, ay: float, v1: complex, lam) -> None:
        """The substep integrated from its start, the avatar predicted at (ax, ay) with velocity
        ``v1``. A corner the chord of the rest of the substep sweeps, or an unwrap at its end, is
        an event of the integration: the rope wraps or unwraps at the first micro-step past it
        and goes on from there (elastic_kernels.py). Without one this is common_substep's free
        flight, call for call."""
        handle = self._handle
        w1 = 1.0 / get_mass(handle)
        stiffness, damping = self._stiffness, self._damping
        v0 = self._v0
        f = (v1 - v0) / h
        x, v = complex(ax, ay) - h * v1, v0  # the start
        sx, sy = self._a0.real, self._a0.imag  # the chord swept: from a substep ago to the prediction
        n = left = direct(micro_steps)(w1, self._span(), stiffness, damping, h)
        d = h / n
        total = 0
        projected = False
        first, pivots = self._corners.first, self.pivots
        last_before = pivots[-1] if pivots else None
        self._start = self._a0
        for _ in range(2 * MAX_WRAPS):
            anchor = pivots[-1].anchor if pivots else self.anchor
            qx, qy = anchor.xy()
            q = complex(qx, qy)
            hit = first(qx, qy, sx, sy, ax, ay, pivots[-1].corner if pivots else -1)
            event, unwrap = NO_EVENT, None
            if hit is not None:
                idx, c, sign = hit
                event = np.array((c[0] - qx, c[1] - qy, -float(sign), 0.0))
            elif pivots:
                px, py = pivots[-2].anchor.xy() if len(pivots) > 1 else self.anchor.xy()
                unwrap = unwound_length(px, py, qx, qy, ax, ay, pivots[-1].sign)
                if unwrap is not None:
                    event = np.array((qx - px, qy - py, float(pivots[-1].sign), UNWRAP_SIN * unwrap))
            x, v, done, fired = direct(integrate_pinned)(q, x, v, f, w1, self._last_rest, self._span(), stiffness,
                                                         damping, d, left, event)
            total += done
            left -= done
            if not fired:
                if hit is not None and pivots:  # (the corner was not reached: an unwrap may still be due)
                    self._unwrap(x.real, x.imag)
                break
            if hit is not None:
                self._add_pivot(self._corners.pivot_point(idx, np.array((qx, qy)), c, sign), idx, sign)
            else:
                self._drop_pivot(unwrap, qx, qy, x.real, x.imag)
            if left == 0:
                break
            # the rest of the substep round the new last fixed point, in micro-steps of its own
            rest_t = left * d
            n = direct(micro_steps)(w1, self._span(), stiffness, damping, rest_t)
            if n == 0:  # too stiff to follow now: the rest of the substep as the projected path does it
                end_v = v + rest_t * f
                end = x + rest_t * end_v
                self._sweep(x.real, x.imag, end.real, end.imag)
                if pivots:
                    self._unwrap(end.real, end.imag)
                if self._objects is not None:
                    self._wrap_boxes(end.real, end.imag)
                self._start = None
                set_velocity(handle, (end_v.real, end_v.imag))
                self._project(rest_t, end.real, end.imag, lam, damp=True)
                p, u = get_position(handle), get_velocity(handle)
                x, v = complex(p.x, p.y), complex(u.x, u.y)
                projected = True
                break
            left, d = n, rest_t / n
            sx, sy = x.real, x.imag
            end = x + rest_t * (v + rest_t * f)
            ax, ay = end.real, end.imag
        else:  # (events to the last: the rest of the substep without any)
            qx, qy = pivots[-1].anchor.xy() if pivots else self.anchor.xy()
            x, v, done, _ = direct(integrate_pinned)(complex(qx, qy), x, v, f, w1, self._last_rest, self._span(),
                                                     stiffness, damping, d, left, NO_EVENT)
            total += done
        if (pivots[-1] if pivots else None) is not last_before:
            self._start = None  # (SHAKE in the contact rounds: the segment starts at a new pivot)
        self.passes = total
        set_position(handle, (x.real, x.imag))
        set_velocity(handle, (v.real, v.imag))
        if projected:
            return
        before = len(pivots)
        if self._objects is not None:
            self._wrap_boxes(x.real, x.imag)
        if len(pivots) != before:  # bent round a moving box: the bent rope projected, as the projected path does
            self._start = None
            self._project(h, x.real, x.imag, lam, damp=True)
            return
        qx, qy = pivots[-1].anchor.xy() if pivots else self.anchor.xy()
        lam[0] = direct(multiplier)(complex(qx, qy), x, self._last_rest, self._span(), stiffness,
                                    h)  # (the contact rounds' start)

    def _common_substep(self, h: float, ax: float, ay: float, v1: complex) -> tuple | None:
        """``_substep_steps`` as one kernel (straight_kernels.py) when the substep is a usual one:
        static fixed points, nothing to reel or hold on the ground, no moving box, and the kernel
        finds no corner to wrap or pivot to unwrap. Returns the avatar's new position, the
        multiplier and the last fixed point ((x + iy, lam, (qx, qy))), or None: nothing done,
        run the steps."""
        finder = self._corners
        fast = self._fast
        if fast is None or fast[0] is not finder.kept or fast[1] is not self.ctx.options:
            fast = self._fast = self._fast_args()
        if fast[2] is None or self._reel_steps > 0:
            return None
        objs = self._objects
        if (objs is not None and objs.boxes) or self.ctx.grip() * h * h > 0.0:
            return None
        _, _, kernel, q, qx, qy, has_index, fixed, kept, points, scratch = fast
        a0 = self._a0
        a0x, a0y = a0.real, a0.imag
        handle = self._handle
        v0 = self._v0
        fly = (v0 is not None and self.ctx.options.free_flight and not self._project_next
               and not self._blocks.near(ax, ay))
        ok, swept, count, an, v, passes, lam0 = kernel(
            ax, ay, a0x, a0y, math.hypot(a0x - qx, a0y - qy), math.hypot(ax - qx, ay - qy), v1,
            1.0 / get_mass(handle), self._last_rest, self._span(), h, fixed, kept, points, scratch,
            0j if v0 is None else v0, fly, self._g, NO_EVENT)
        if not ok:
            return None
        if swept and has_index:
            finder.sweeps += 1
            finder.candidates += count
        self._start = a0
        self.passes = passes
        set_position(handle, (an.real, an.imag))
        set_velocity(handle, (v.real, v.imag))
        return an, lam0, q

    def _fast_args(self) -> tuple:
        """What ``_common_substep`` passes its kernel that changes only with the pivots, the
        parameters, the options and the corner finder's kept box (which its first two items are;
        the third is None where the kernel never applies: moving fixed points, an index that
        scans); the kernel's ``fixed`` array (straight_kernels.FIXED_ITEMS) among them."""
        finder, opts = self._corners, self.ctx.options
        index = finder.index
        key = (finder.kept, opts)
        if self._moving or not (opts.common_kernel and opts.pinned_fast_path):
            return key + (None,)
        if index is None:
            near, kept, scratch, points = _NO_CORNERS
        elif finder.kept is None or index.scan:
            return key + (None,)
        else:
            (near, kept, scratch), points = finder.kept, index.points
        pivots = self.pivots
        if pivots:
            pv = pivots[-1]
            (qx, qy), exclude = pv.anchor.xy(), pv.corner
            px, py = pivots[-2].anchor.xy() if len(pivots) > 1 else self.anchor.xy()
            nu, sign = math.hypot(qx - px, qy - py), float(pv.sign)
        else:
            (qx, qy), exclude = self.anchor.xy(), -1
            px = py = nu = sign = 0.0
        fixed = np.array((qx, qy, px, py, nu, sign, exclude, bool(pivots), index is not None, self._stiffness,
                          self._damping, self._iterations, chain_solver.SHAKE_PASSES, chain_solver.SHAKE_STALL,
                          near[0], near[1], near[2], near[3]), dtype=np.float64)
        return key + (direct(common_substep), (qx, qy), qx, qy, index is not None, fixed, kept, points, scratch)

    def _contact_rounds(self, h: float, lam) -> tuple[float, float]:
        """The projection can pull the avatar into a block it is pressed against (pymunk solved
        the contacts before the rope). Alternate contact push-out and projection a few times;
        the contact has the last word, so the avatar never stays inside a block. Returns where
        the avatar ends."""
        handle = self.ctx.avatar._body
        for last_round in (False, False, True):
            p = get_position(handle)
            bx, by = p.x, p.y
            if not self._blocks.push_out(bx, by):
                return bx, by
            p = get_position(handle)
            ax, ay = p.x, p.y
            self._sweep(bx, by, ax, ay)
            self._unwrap(ax, ay)
            if not last_round:
                self._project(h, ax, ay, lam, damp=False)
        return ax, ay

    def _follow_bodies(self, h: float) -> None:
        """Moving fixed points: predict the dynamic bodies as the avatar is (symplectic Euler), and
        let the rope slide over its pivots: the moving segment takes up what the fixed ones lost."""
        for body, v0, w0 in self._body_v0:
            v, p = body.velocity, body.position
            body.position = (p.x + h * (v.x - v0.x), p.y + h * (v.y - v0.y))
            body.angle = body.angle + h * (body.angular_velocity - w0)
        self._body_v0 = []
        self._rebase_fixed()

    def _rebase_fixed(self) -> None:
        """The fixed points moved: the moving segment takes up (or gives) what the fixed ones lost
        (or gained), so the whole rope's rest length stays as it was."""
        fixed = self._fixed_length()
        self._last_rest = max(self._last_rest - (fixed - self._fixed_ref), MIN_LAST)
        self._fixed_ref = fixed

    # --- projection (the solves in projection.py) --------------------------------------
    def _project(self, h: float, ax: float, ay: float, lam, damp: bool) -> None:
        """Project the moving segment with the avatar at (ax, ay)."""
        if self._moving:
            self._project_general(h, (ax, ay), lam, damp)
        elif self.ctx.options.pinned_fast_path:
            qx, qy = self._last_xy()
            self._project_static(h, complex(qx, qy), complex(ax, ay), lam, damp, None)
        else:
            self._project_reference(h, (ax, ay), lam, damp)

    def _project_static(self, h: float, q: complex, a: complex, lam, damp: bool, v1: complex | None) -> None:
        """The moving segment from a static point ``q``, in plain Python and scalar kernels; ``v1``:
        the avatar's velocity (None: read it)."""
        handle = self.ctx.avatar._body
        w1 = 1.0 / get_mass(handle)
        if v1 is None:
            vel = get_velocity(handle)
            v1 = complex(vel.x, vel.y)
        rest, span = self._last_rest, self._span()
        alpha_t = span / self._stiffness / (h * h)
        iterations = int(self.ctx.params()["physics.iterations"])
        tol = 1e-7 * rest
        grip_h2 = self.ctx.grip() * h * h
        grounded = (project_grounded((q, a), (0.0, w1), rest, alpha_t, lam, iterations, tol, grip_h2)
                    if grip_h2 > 0.0 else None)
        if grounded is not None:
            zn, act, self.passes = grounded
            an, active = complex(zn[1]), bool(act[0])
        else:
            an, active, self.passes, lam[0] = project_pinned(q, a, self._start, w1, rest, alpha_t, lam[0],
                                                             iterations, tol, chain_solver.SHAKE_PASSES,
                                                             chain_solver.SHAKE_STALL)
        v1 += (an - a) / h
        if damp and self._damping > 0.0 and active:  # a slack rope neither pushes nor damps
            d = an - q
            n = d / max(abs(d), 1e-12)
            b_h = h * self._damping / span
            mu = (v1 * n.conjugate()).real / (w1 + 1.0 / b_h)  # chain_solver.damp, one segment
            v1 -= w1 * n * mu
        set_position(handle, (an.real, an.imag))
        set_velocity(handle, (v1.real, v1.imag))

    def _project_reference(self, h: float, a: np.ndarray, lam: np.ndarray, damp: bool) -> None:
        """``_project_static`` by the numpy chain solver, the reference the tests compare it with
        (the last fixed point is static here: a non-static one takes the general solve)."""
        av = self.ctx.avatar
        last = self._last_anchor()
        q, va = last.world(), last.velocity()
        z = np.array((complex(q[0], q[1]), complex(a[0], a[1])))
        v = np.array((complex(va[0], va[1]), complex(av.velocity.x, av.velocity.y)))
        w = np.array((0.0, 1.0 / av.mass))
        rest, span = np.array((self._last_rest,)), np.array((self._span(),))
        alpha_t = span / self._stiffness / (h * h)
        iterations = int(self.ctx.params()["physics.iterations"])
        grounded = project_grounded(z, w, rest[0], alpha_t[0], lam, iterations, 1e-7 * rest[0],
                                    self.ctx.grip() * h * h)
        if grounded is not None:
            zn, active, self.passes = grounded
        else:
            # the correction acts along the segment as it was at the start of the substep (SHAKE)
            start = None if self._start is None else np.array((z[0], self._start))
            zn, active, self.passes = chain_solver.project(z, w, rest, alpha_t, lam, iterations, 1e-7 * rest[0],
                                                           unilateral=True, z_start=start, min_cos=SHAKE_MIN_COS)
        v = v + (zn - z) / h
        if damp and self._damping > 0.0 and active.all():  # a slack rope neither pushes nor damps
            v = chain_solver.damp(v, zn, w, h * self._damping / span)
        av.position = (float(zn[1].real), float(zn[1].imag))
        av.velocity = (float(v[1].real), float(v[1].imag))

    def _project_general(self, h: float, a: np.ndarray, lam: np.ndarray, damp: bool) -> None:
        """The whole polyline as one unilateral constraint, sum of lengths <= rest (module docstring)."""
        av = self.ctx.avatar
        anchors = self._fixed_anchors()
        bodies, owner = _dynamic_bodies(anchors)
        fixed = np.array([complex(*an.world()) for an in anchors])
        rb = rigids(fixed, owner, np.array([1.0 / b.mass for b in bodies]),
                    np.array([inverse_moment(b) for b in bodies]),
                    np.array([complex(*b.local_to_world(b.center_of_gravity)) for b in bodies]))
        w_av = 1.0 / av.mass
        a0 = complex(a[0], a[1])
        rest_last = self._last_rest
        total = self._fixed_ref + rest_last
        alpha = total / self._stiffness / (h * h)  # (the stretch spreads over the whole rope: _span)
        iterations = int(self.ctx.params()["physics.iterations"])
        res = project_general(fixed, rb, a0, w_av, total, alpha, lam, iterations,
                              1e-7 * rest_last, self.ctx.grip() * h * h)
        self.passes = res.passes
        # Positions and velocities follow the moves (Δv = Δx / h).
        v_av = complex(av.velocity.x, av.velocity.y) + (res.z_av - a0) / h
        vb = np.array([complex(*b.velocity) for b in bodies]) + res.dc / h
        wb = np.array([b.angular_velocity for b in bodies]) + res.dth / h
        if damp and res.active and self._damping > 0.0:
            # The stretch rate of the whole rope, including the points on kinematic bodies.
            vel = np.array([complex(*an.body.velocity_at_world_point((p.real, p.imag)))
                            for an, p in zip(anchors, res.z[:-1])])
            v_av = damp_general(rb, res, vel, v_av, vb, wb, w_av, h * self._damping / total)
        av.position = (float(res.z_av.real), float(res.z_av.imag))
        av.velocity = (float(v_av.real), float(v_av.imag))
        for k, b in enumerate(bodies):
            b.angle = b.angle + float(res.dth[k])
            c = rb.cog[k] + res.dc[k]
            off = b.local_to_world(b.center_of_gravity) - b.position  # the cog, rotated
            b.position = (float(c.real) - off.x, float(c.imag) - off.y)
            b.velocity = (float(vb[k].real), float(vb[k].imag))
            b.angular_velocity = float(wb[k])
        if bodies:  # the pull moved the fixed points on them: the rope slides over its pivots (_follow_bodies)
            self._rebase_fixed()

    # --- control --------------------------------------------------------------------
    @property
    def rest_length(self) -> float:
        return self._fixed_length() + self._last_rest + self._reel_pending

    @property
    def last_rest(self) -> float:
        """Rest length of the moving (elastic) segment, metres (including a reel in progress)."""
        return self._last_rest + self._reel_pending

    def _span(self) -> float:
        """The rest length the moving segment's stretch spreads over: the whole rope's. The rope
        slides freely round its pivots, so it stretches evenly along all of it (a stiffness of
        EA / span, not EA / its own rest length), and a wrap or an unwrap leaves its tension as it
        was."""
        if not self.pivots:
            return self._last_rest
        return self._fixed_length() + self._last_rest

    def _reel_amount(self, length: float) -> float:
        return max(float(length) - self._fixed_length(), MIN_LAST) - self._last_rest

    def apply_params(self, params: Mapping[str, Any]) -> None:
        stiffness = float(params["rope.stiffness"])
        if stiffness != self._stiffness:  # a flight would release the old stretch at the new EA at once
            self._project_next = True
        self._stiffness = stiffness
        self._g = complex(*self.ctx.space.gravity)
        self._damping = float(params["rope.damping"])
        self._iterations = int(params["physics.iterations"])
        self._fast = None

    # --- state ------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        av = self.ctx.avatar.position
        return np.array(self._fixed_points() + [(av.x, av.y)])

    # (the base class's numpy versions of these two cost more than the rope's own step: a few points)
    @property
    def length(self) -> float:
        q = self._last_xy()
        av = get_position(self._handle)
        return self._fixed_length() + math.hypot(av.x - q[0], av.y - q[1])

    def fault(self) -> str | None:
        av = get_position(self._handle)
        pts = [(av.x, av.y)] + self._fixed_points()
        isfinite = math.isfinite
        for x, y in pts:
            if not (isfinite(x) and isfinite(y)):
                return "non-finite rope state"
        x0, y0, x1, y1 = self.ctx.bounds
        for x, y in pts:
            if x < x0 or x > x1 or y < y0 or y > y1:
                return "rope left the level"
        return None

    def energy(self, gravity: float) -> float:
        av, q = self.ctx.avatar.position, self._last_xy()
        d = math.hypot(av.x - q[0], av.y - q[1])
        stretch = max(d - self._last_rest, 0.0)
        return 0.5 * self._stiffness / self._span() * stretch * stretch

    @property
    def body_count(self) -> int:
        return 0

    @property
    def constraint_count(self) -> int:
        return 1

    def remove(self) -> None:
        # Nothing was added to the space: the pivots are points on existing bodies.
        self.pivots.clear()
        self._fast = self._fixed_static = None
