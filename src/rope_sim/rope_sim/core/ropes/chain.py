"""Chain ropes: a series of point masses from the anchor to the avatar.

The interior points are pymunk bodies with circle shapes, so pymunk integrates
gravity and resolves their contacts with blocks and level objects; after each
substep the chain's lengths are projected exactly (chain_solver.project) and
the velocities follow the corrected positions (position-based dynamics). The
state is read and written in place in the bodies' Chipmunk structs, once each way
per substep (body_mirror.py).

Spring rope: compliant segments, compliance = l / EA per segment (XPBD), plus
implicit axial damping; or the prototype's explicit force law as reference.
Rigid rope: balls about one spacing in diameter, inextensible segments.

Anchor on a moving body: node 0 is the anchor point, read from its body each substep (so it
follows a platform, a crate or a lever). On a dynamic body it takes part in the projection with
the body's effective inverse mass at the point along the first segment (coupling.py), and its
correction goes back to the body as a positional and a velocity impulse at the point: the rope
pulls the crate as hard as the crate pulls the rope. Kinematic and static anchors have w = 0.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import pymunk

from . import chain_solver, substep_kernels
from .base import ROPE_FILTER, Anchor, Rope, RopeContext
from .body_io import get_mass
from .body_mirror import BodyMirror, space_gravity, wake_all
from .rest import RestMemo
from .shape_gate import ShapeGate
from .coupling import apply_correction, is_dynamic, point_inverse_mass
from .grip import holds

TOLERANCE = 1e-6  # Newton stops once every segment is within this fraction of its spacing
MAX_STRETCH = 3.0  # a chain longer than this many times its rest length has blown up
# Below this avatar-end speed (m/s) the projection is solved to the exact closest point (full
# Newton), which sets the rope's rest shape and tension; faster, Gauss-Newton's cheaper result
# (see chain_solver._gauss_newton) is used: at 2 substeps the swinging default scene costs the same.
SETTLE_SPEED = 0.1
SETTLE_ACCEL = 1e-5  # m/s²: the force (per unit mass) the settling projection may be off by
MAX_SPACINGS_PER_SUBSTEP = 1.0  # a point moving farther in one substep makes the frame take more
MAX_SUBSTEPS = 16  # ... but never more than this many per frame
CALM_SUBSTEPS = 30  # converged projections in a row before restore_swing acts
CONTACT_ROUNDS = 3  # length projection / block push-out alternations per substep (push-out last)
# A substep is about as hard as the one before it. Once Gauss-Newton has run out of its share
# HARD_RUN projections in a row (full Newton finished them), it gets HARD_GN_PASSES until it
# converges again: long chains need full Newton in most substeps, short ones only now and then.
HARD_RUN = 3
HARD_GN_PASSES = 4
_NO_CANDIDATES = (np.zeros(0, dtype=np.int64), np.zeros(1), None, np.array((1.0, 0.0, 0.0, 0.0)))  # (no blocks)
# blocks whose candidates push_out has not looked up for these points yet: chain_substep stops at RAW
_UNKNOWN_CANDIDATES = _NO_CANDIDATES[:3] + (np.full(4, np.inf),)
_NO_DAMPING = np.ones(1)  # (also the masses when the swing is not restored)
_NO_BLOCKS = np.zeros((4, 0))


def _rows(blocks) -> np.ndarray:
    return _NO_BLOCKS if blocks is None else blocks.rows



class ChainRope(Rope):
    """Shared machinery of the spring and rigid ropes."""

    radius_factor = 0.25  # point radius as a fraction of the spacing
    max_radius = 0.05
    compliant = True

    def __init__(self, ctx: RopeContext, anchor: Anchor, rest_length: float, params: Mapping[str, Any]):
        super().__init__(ctx, anchor)
        spacing = float(params["rope.segment_length"])
        n = max(1, int(round(rest_length / spacing)))
        self.spacing = rest_length / n
        self.node_mass = float(params["rope.mass"]) / n  # constant linear density while reeling
        self.radius = min(self.radius_factor * self.spacing, self.max_radius)
        bb = [sh.bb for sh in ctx.avatar.shapes]
        # less the contact slop pymunk allows, so an avatar resting on the floor is not lifted off it
        self._avatar_half = (max((b.right - b.left) / 2 for b in bb) if bb else 0.0) - 2.0 * ctx.space.collision_slop
        self.rest = np.full(n, rest_length / n)
        self.method = "xpbd"
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])
        self.bodies: list[pymunk.Body] = []
        self.shapes: list[pymunk.Shape] = []
        a = anchor.world()
        av = ctx.avatar
        b = np.array((av.position.x, av.position.y))
        va = anchor.velocity()
        vb = np.array((av.velocity.x, av.velocity.y))
        for i in range(1, n):
            f = i / n
            self._add_node(len(self.bodies), a + f * (b - a), va + f * (vb - va))
        self.gate = ShapeGate(len(self.bodies), ctx.partners)
        self.mirror = BodyMirror()
        self._woken = False  # whether the first substep woke the space (_wake)
        self._static_anchor = complex(a[0], a[1]) if anchor.is_static else None
        self._rechoose()
        self._x = np.array([complex(*a)] + [complex(*bd.position) for bd in self.bodies] + [complex(*b)])
        self._v = np.zeros_like(self._x)
        self._dynamic_anchor = is_dynamic(anchor.body)
        self._anchor_v0 = 0j  # anchor point velocity before space.step (dynamic anchor)
        self.anchor_tension = 0.0
        self._calm = 0  # substeps since the projection last ran out of passes
        self._converged = True  # whether the last projection round reached the length tolerance
        self._gn_passes = chain_solver.GAUSS_NEWTON_PASSES  # Gauss-Newton's share of the next projection
        self._hard = 0  # projections in a row that full Newton finished
        self.rest_memo = RestMemo()  # the settled substep, while it repeats itself (rest.py)
        self._alpha_key: tuple | None = None
        self._alpha_rest: np.ndarray | None = None
        self._alpha_t = np.zeros(0)
        self._damp_key: tuple | None = None
        self._damp_rest: np.ndarray | None = None
        self._damp_h = np.zeros(0)
        self._masses: tuple = (None, np.zeros(0))  # (inverse masses they were made from, masses)
        self._summary_of: tuple = (None, None, None)  # (x, v, their state_summary)
        self._rest_sum: tuple = (None, 0.0)  # (rest, its sum)
        self._scratch = (np.zeros(0, dtype=np.complex128),) * 2  # mirrored_substep's x, v as pymunk left them
        self._plan: tuple = (None,) * 9  # _make_plan's

    # --- bodies -------------------------------------------------------------------
    def _add_node(self, index: int, pos, vel) -> None:
        body = pymunk.Body(self.node_mass, float("inf"))
        body.position = (float(pos[0]), float(pos[1]))
        body.velocity = (float(vel[0]), float(vel[1]))
        shape = pymunk.Circle(body, self.radius)
        shape.filter = ROPE_FILTER
        shape.friction = 0.4
        shape.elasticity = 0.0
        self.ctx.space.add(body, shape)
        self.bodies.insert(index, body)
        self.shapes.insert(index, shape)
        gate = getattr(self, "gate", None)  # (None while __init__ adds the first points)
        if gate is not None:
            gate.insert(index, self.ctx.space)

    def _remove_node(self, index: int) -> None:
        body, shape = self.bodies.pop(index), self.shapes.pop(index)
        self.gate.remove(index, shape, self.ctx.space)
        self.ctx.space.remove(body)

    def _rechoose(self) -> None:
        self.mirror.choose(self.bodies + [self.ctx.avatar])
        self._w = np.concatenate(([0.0], np.full(len(self.bodies), 1.0 / self.node_mass),
                                  [1.0 / self.ctx.avatar.mass]))
        # the anchor is on a block: it does not move out of it
        self._movable = np.ones(len(self._w), dtype=bool)
        self._movable[0] = False
        self._radii = np.full(len(self._w), self.radius)
        self._radii[-1] = self._avatar_half
        self._gravity_key = None

    # --- state exchange -----------------------------------------------------------
    def _gather(self) -> tuple[np.ndarray, np.ndarray]:
        if self._static_anchor is not None:  # a point on the level never moves: ask pymunk once
            za, va = self._static_anchor, 0j
        else:
            a, vv = self.anchor.world(), self.anchor.velocity()
            za, va = complex(a[0], a[1]), complex(vv[0], vv[1])
        return self.mirror.read(za, va)

    def _scatter(self, x: np.ndarray, v: np.ndarray) -> None:
        self.mirror.write(x, v)
        self._x, self._v = x, v

    def _weights(self, x: np.ndarray | None = None) -> np.ndarray:
        w = self._w
        w[-1] = 1.0 / self.ctx.avatar.mass  # avatar.mass is a live parameter
        w[0] = 0.0
        if self._dynamic_anchor:
            if x is None:
                x = self._x
            d = x[1] - x[0]
            n = d / abs(d) if abs(d) > 1e-12 else 1.0 + 0j
            w[0] = point_inverse_mass(self.anchor.body, (x[0].real, x[0].imag), (n.real, n.imag))
        return w

    def _wake(self) -> None:
        """Wake every body of the space at the rope's first write: nothing sleeps while a rope exists
        (World._update_sleep), so what slept wakes when it comes, and sleep counts from 0 once it goes
        (pymunk's idle times stand still meanwhile)."""
        wake_all(self.ctx.space)
        self._woken = True

    def _push_anchor(self, x0: complex, v0: complex, x1: complex, v1: complex, w0: float, h: float) -> None:
        """Give the anchor's body the correction the projection made to node 0 (see coupling.py)."""
        if not self._dynamic_anchor or w0 <= 0.0:
            return
        p = (x1 - x0) / w0
        j = (v1 - v0) / w0
        if p == 0 and j == 0:
            return
        apply_correction(self.anchor.body, (x0.real, x0.imag), (p.real, p.imag), (j.real, j.imag), h)

    # --- stepping -------------------------------------------------------------------
    def pre_substep(self, h: float) -> None:
        if self._reel_steps > 0:  # (adds or removes points: before pymunk steps them)
            self._set_rest(self._rest_total() + self._reel_share())
        if self._dynamic_anchor:
            va = self.anchor.velocity()
            self._anchor_v0 = complex(va[0], va[1])
        if self.method != "explicit":
            return
        if not self._woken:
            self._wake()
        x, v = self._gather()
        k = self._stiffness / self.rest
        b = self._damping / self.rest
        f = chain_solver.explicit_forces(x, v, self.rest, k, b)
        w = self._weights(x)
        v = v + h * f * w
        self._scatter(x, v)
        if self._dynamic_anchor and w[0] > 0.0:  # the spring's pull on the anchor's body
            j = h * f[0]
            apply_correction(self.anchor.body, (x[0].real, x[0].imag), (0.0, 0.0), (j.real, j.imag), h)
        self.tension = float(max(k[-1] * (abs(x[-1] - x[-2]) - self.rest[-1]), 0.0))

    def post_substep(self, h: float) -> None:
        if self.method == "explicit":
            self._x, self._v = self._gather()
            return
        if not self._woken:
            self._wake()
        grip = self.ctx.grip()  # N the avatar's feet hold now (0: not standing still on the ground)
        gravity = space_gravity(self.ctx.space)
        done = None
        if grip == 0.0 and self.rest_memo.empty and not self._dynamic_anchor and len(self.rest) > 1:
            # the common substep, in one compiled call from the bodies' state to the bodies' state
            raw = self._mirrored_substep(h, gravity)
            if raw is None:
                return
            x, v, settling, done = raw
        else:
            x, v = self._gather()
            # (not for an avatar standing on the ground: its feet, not the rope, set where it rests)
            settling = abs(v[-1]) < SETTLE_SPEED and grip == 0.0
        # what a resting substep depends on: only to recall the stored one or to store this one
        key = self._rest_key(h, grip, gravity) if settling or not self.rest_memo.empty else None
        if key is None and not self.rest_memo.empty:
            self.rest_memo.clear()
        again = self.rest_memo.recall(key, x, v) if key is not None else None
        if again is not None:
            self._scatter(*again)
            return
        w = self._weights(x)
        w0 = float(w[0])
        alpha_t = self._compliance(h)
        exact = SETTLE_ACCEL * h * h if settling else 0.0  # off the closest point by at most this (m)
        # pymunk moved the positions with the velocities from before this substep's gravity:
        # predict with the new velocities (symplectic Euler), so gravity enters the projection
        # now, not one substep late (a rope started at rest on its equilibrium stays there).
        g = self._pending_gravity(h, gravity)
        v_in, v_in0 = v, v[0]
        # the common substep in one compiled call, as above (a single segment projects as the straight rope's)
        if done is None and grip == 0.0 and not self._dynamic_anchor and len(self.rest) > 1:
            done = self._substep_kernel(x, v, g, w, alpha_t, h, exact)
            if done[0] == substep_kernels.DONE:
                _, xn, v, lam = done
        if done is None or done[0] != substep_kernels.DONE:
            xp = x + g * h
            xn, lam = self._project(xp, w, alpha_t, h, v, exact, done and done[1:])
            if grip > 0.0 and w[-1] > 0.0 and lam[-1] > 0.0 and (xn[-1] - xp[-1]).real != 0.0:
                # The rope pulled the feet of an avatar standing still on the ground: they hold it
                # up to their grip. Project again with the avatar end fixed, and keep that if it
                # converged, no segment pushes (a straight two-sided chain would shove what is at
                # its other end) and the feet can take the pull. The projection moves the avatar
                # after pymunk's contacts, so without this reeling in a light crate drags the
                # standing avatar along the floor.
                held = w.copy()
                held[-1] = 0.0
                xh, lh = self._project(xp, held, alpha_t, h, v, exact)
                if self._converged and float(lh.min()) >= 0.0 and self._feet_hold(xh, lh, grip, 1.0 / w[-1], h):
                    xn, lam, w = xh, lh, held
            damped = self.compliant and self._damping > 0.0
            v = chain_solver.projected_velocities(v, xn, xp, w, h, self._damping_h(h) if damped else None)
        self._scatter(xn, v)  # (the chain's bodies; a dynamic anchor's body after it)
        if self._dynamic_anchor:
            self._push_anchor(x[0], v_in0, xn[0], v[0], w0, h)
        # compliant: T = EA·strain of the end segments, from the final geometry: the multipliers
        # summed over the contact rounds overstate it when a block pushes the points back
        self.anchor_tension, self.tension = substep_kernels.end_tensions(xn, lam, self.rest, self._stiffness, h,
                                                                         self.compliant)
        if key is not None and settling and self._converged and w is self._w:
            # (within a tenth of what the settling projection resolves, as a force per unit mass)
            self.rest_memo.store(key, x, v_in, xn, v, 0.1 * SETTLE_ACCEL * h * h, 0.1 * SETTLE_ACCEL * h)

    def _mirrored_substep(self, h: float, gravity: tuple[float, float]) -> tuple | None:
        """The common substep (an anchor that is not dynamic, no feet on the ground, no resting
        substep kept, two segments or more) by substep_kernels.mirrored_substep, which reads the
        state from the bodies and writes the result back itself (body_mirror.py). None when it finished the
        substep, else (x, v as pymunk left them, settling, (RAW, xn, λ, passes, converged) of its
        first projection) for post_substep to carry on from."""
        mirror = self.mirror
        x, v = self._scratch
        count = len(self._w)
        if x.shape[0] != count:
            x, v = self._scratch = np.empty(count, dtype=np.complex128), np.empty(count, dtype=np.complex128)
        static = self._static_anchor
        if static is not None:
            za, va = static, 0j
        else:
            a, vv = self.anchor.world(), self.anchor.velocity()
            za, va = complex(a[0], a[1]), complex(vv[0], vv[1])
        xn, vn = np.empty(count, dtype=np.complex128), np.empty(count, dtype=np.complex128)
        w = self._w  # (_weights: the anchor's 0 stays, as the anchor is not dynamic)
        inv_mass = 1.0 / get_mass(self.ctx.avatar._body)  # (avatar.mass is a live parameter)
        w[-1] = inv_mass
        g = self._pending_gravity(h, gravity)
        lam = np.zeros(len(self.rest))
        iterations = int(self.ctx.params()["physics.iterations"])
        share = self._gn_passes
        restore = inv_mass > 0.0 and self._calm + 1 > CALM_SUBSTEPS  # (static or kinematic anchor)
        blocks = self.ctx.blocks
        if blocks is None:
            cand = _NO_CANDIDATES
        else:
            cand = blocks.candidates(count, self._radii, self._movable) or _UNKNOWN_CANDIDATES
        plan = self._plan
        if plan[0] != h or plan[1] is not self.rest or plan[2] != self._stiffness or plan[3] != self._damping:
            plan = self._make_plan(h)
        settle_exact = plan[4]
        run = substep_kernels.mirrored_substep
        status, settling, passes, converged, first, unsettled, tension_a, tension_b, summary = run(
            mirror.memory, mirror.slots, za, va, x, v, SETTLE_SPEED, settle_exact, xn, vn, g, h, w, self.rest,
            plan[5], lam, iterations, plan[6], share, chain_solver.REAIM_MAX_PASSES, restore, self._x, cand[1],
            self._movable, _rows(blocks), cand[0], cand[3], plan[7], plan[8], CONTACT_ROUNDS,
            chain_solver.GAUSS_NEWTON_PASSES, HARD_GN_PASSES, self._stiffness, self.compliant)
        if status != substep_kernels.DONE:
            return x.copy(), v.copy(), settling, (status, xn, lam, passes, converged)
        self._x, self._v = xn, vn
        self._summary_of = (xn, vn, summary)  # (state_summary's, for this frame's fault check and substep count)
        self.anchor_tension, self.tension = tension_a, tension_b
        self.passes, self._converged = first, True
        self._count_first_round(share, iterations, settle_exact if settling else 0.0)
        self.passes, self._converged = passes, converged  # (the last contact round's, if any)
        if unsettled:
            self._calm = 0
        if settling and converged:
            self._keep_rest(h, gravity, x, v)
        return None

    def _keep_rest(self, h: float, gravity: tuple[float, float], x: np.ndarray, v: np.ndarray) -> None:
        """Keep a converged settling substep of ``_mirrored_substep`` (from x, v to the rope's state
        now) for RestMemo, as post_substep does its own."""
        key = self._rest_key(h, 0.0, gravity)
        if key is not None:
            self.rest_memo.store(key, x, v, self._x, self._v, 0.1 * SETTLE_ACCEL * h * h, 0.1 * SETTLE_ACCEL * h)

    def _make_plan(self, h: float) -> tuple:
        """mirrored_substep's arguments that change only with the step, EA, the damping or the rest
        lengths: (h, rest, EA, damping, settling tolerance, α̃, length tolerance, h·b, damped)."""
        damped = self.compliant and self._damping > 0.0
        self._plan = (h, self.rest, self._stiffness, self._damping, SETTLE_ACCEL * h * h, self._compliance(h),
                      TOLERANCE * self.spacing, self._damping_h(h) if damped else _NO_DAMPING, damped)
        return self._plan

    def _substep_kernel(self, x, v, g, w, alpha_t, h, exact) -> tuple:
        """The substep by substep_kernels.chain_substep: (DONE, xn, v, λ) when it finished it,
        else (RAW, xn, λ, passes, converged) of its first projection, for ``_project``."""
        lam = np.zeros(len(self.rest))
        iterations = int(self.ctx.params()["physics.iterations"])
        share = self._gn_passes
        restore = not self._dynamic_anchor and w[-1] > 0.0 and self._calm + 1 > CALM_SUBSTEPS
        blocks = self.ctx.blocks
        if blocks is None:
            cand = _NO_CANDIDATES
        else:
            cand = blocks.candidates(len(x), self._radii, self._movable) or _UNKNOWN_CANDIDATES
        damped = self.compliant and self._damping > 0.0
        b_h = self._damping_h(h) if damped else _NO_DAMPING
        status, xn, vn, passes, converged, first, unsettled = substep_kernels.chain_substep(
            x, v, g, h, w, self.rest, alpha_t, lam, iterations, TOLERANCE * self.spacing, exact, share,
            chain_solver.REAIM_MAX_PASSES, restore, self._point_masses(w) if restore else _NO_DAMPING, self._x,
            cand[1], self._movable, _rows(blocks), cand[0], cand[3], b_h, damped, CONTACT_ROUNDS,
            chain_solver.GAUSS_NEWTON_PASSES, HARD_GN_PASSES)
        if status == substep_kernels.DONE:
            self.passes, self._converged = first, True
            self._count_first_round(share, iterations, exact)
            self.passes, self._converged = passes, converged  # (the last contact round's, if any)
            if unsettled:
                self._calm = 0
            return status, xn, vn, lam
        return status, xn, lam, passes, converged

    def _count_first_round(self, share: int, iterations: int, exact: float) -> None:
        """The first projection round's counts: Gauss-Newton's next share, and calm substeps."""
        if self.ctx.options.adaptive_share:  # (HARD_RUN)
            # Only the first round, and any projection that did not converge (the settling
            # one too) starts the count again: full Newton from the short share's iterate can
            # stall where it converges from the long share's
            if not self._converged:
                self._hard = 0
            elif not exact:  # (the settling projection is full Newton from the start)
                ran_out = self.passes > chain_solver.gauss_newton_share(iterations, share)
                self._hard = self._hard + 1 if ran_out else 0
            self._gn_passes = HARD_GN_PASSES if self._hard >= HARD_RUN else chain_solver.GAUSS_NEWTON_PASSES
        if not self._converged:
            self._calm = 0
        else:
            self._calm += 1

    def _compliance(self, h: float) -> np.ndarray:
        """α̃ = compliance / h² per segment (0: inextensible), kept while h, EA and the rest lengths are."""
        key = (h, self._stiffness, self.compliant)
        if key != self._alpha_key or self._alpha_rest is not self.rest:
            self._alpha_key, self._alpha_rest = key, self.rest
            self._alpha_t = self.rest / self._stiffness / (h * h) if self.compliant else np.zeros_like(self.rest)
        return self._alpha_t

    def _damping_h(self, h: float) -> np.ndarray:
        """h·b per segment (b = damping / rest length), kept while h, the damping and the rest lengths are."""
        key = (h, self._damping)
        if key != self._damp_key or self._damp_rest is not self.rest:
            self._damp_key, self._damp_rest = key, self.rest
            self._damp_h = h * self._damping / self.rest
        return self._damp_h

    def _rest_key(self, h: float, grip: float, gravity) -> tuple | None:
        """What a resting substep's result depends on besides its input state (rest.py); None when
        it cannot rest: a moving anchor, reeling, or feet on the ground holding the rope."""
        if self._static_anchor is None or self._reel_steps or grip != 0.0:
            return None
        p = self.ctx.params()
        return (h, self._stiffness, self._damping, self.ctx.avatar.mass, id(self.rest), p["physics.iterations"],
                (gravity[0], gravity[1]))

    def at_rest(self, substeps: int) -> bool:
        """Whether the last ``substeps`` substeps all reused the resting result and nobody moved a
        body since: the next frame would repeat the last one exactly (World._frame_repeats)."""
        if self.rest_memo.hits < substeps:
            return False
        x, v = self._gather()
        return np.array_equal(x, self._x) and np.array_equal(v, self._v)

    def _project(self, xp: np.ndarray, w: np.ndarray, alpha_t: np.ndarray, h: float, v: np.ndarray,
                 exact: float, raw: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The length projection alternated with the block push-out (push-out last), and the
        swing restoration after the first round. Returns the positions and the multipliers.
        ``raw``: (positions, multipliers, passes, converged) of the first round's projection, made
        already (``_substep_kernel``)."""
        lam = np.zeros(len(self.rest)) if raw is None else raw[1]
        iterations = int(self.ctx.params()["physics.iterations"])
        tol = TOLERANCE * self.spacing
        blocks = self.ctx.blocks
        xn = xp
        start = self._x  # where this substep started
        first = True
        for _ in range(CONTACT_ROUNDS if blocks is not None else 1):
            share = self._gn_passes if first else chain_solver.GAUSS_NEWTON_PASSES
            x_in, lam_in = xn, (lam.copy() if not first else None)  # (None: the first round starts from 0)
            if first and raw is not None:
                xn, self.passes, self._converged = raw[0], raw[2], raw[3]
            else:
                xn, self.passes = chain_solver.project_chain(xn, w, self.rest, alpha_t, lam, iterations, tol, exact,
                                                             share)
                # (a projection that converged on its last pass used the whole budget too: it
                # counts as converged, or it would pause restore_swing)
                self._converged = self.passes < iterations or chain_solver.lengths_converged(
                    xn, self.rest, alpha_t, lam, tol)
            if not self._converged and not exact:
                # Full Newton can stall (no step passes its line search) from one Gauss-Newton
                # share's iterate and converge from the other's; a stalled result leaves a segment
                # stretched by millimetres, which is energy. Which substep stalls is down to
                # rounding, so solve that substep once more from the other share.
                other = HARD_GN_PASSES if share != HARD_GN_PASSES else chain_solver.GAUSS_NEWTON_PASSES
                lam2 = lam_in.copy() if lam_in is not None else np.zeros(len(lam))
                x2, p2 = chain_solver.project_chain(x_in, w, self.rest, alpha_t, lam2, iterations, tol, 0.0, other)
                if p2 < iterations or chain_solver.lengths_converged(x2, self.rest, alpha_t, lam2, tol):
                    xn, lam[:], self.passes, share, self._converged = x2, lam2, p2, other, True
            if first:
                self._count_first_round(share, iterations, exact)
            elif not self._converged:
                self._calm = 0
            # Only while the projection keeps converging: turning a chain whose projection falls
            # short feeds its error into the swing (and can blow its energy up).
            # (it turns the chain about node 0, static or on a kinematic body: not while the avatar
            # end is pinned, w = 0, too, nor on a dynamic body, which the rope moves, nor while the
            # feet hold the avatar on the ground, where the turn would slide it along the floor)
            if (first and not self._dynamic_anchor and w[-1] > 0.0 and self._calm > CALM_SUBSTEPS
                    and self.ctx.grip() == 0.0):
                m = self._point_masses(w)
                xn = chain_solver.restore_swing(xn, start, v, m, h)
            first = False
            if blocks is None:
                break
            # the points by their radius, and the avatar too: a box that does not rotate, so its
            # centre against blocks grown by its half size is exact; without this a heavy reel-in
            # pulls it through a thin block
            xn, touched = blocks.push_out(xn, self._radii, self._movable)
            if not touched:
                break
        return xn, lam

    def _point_masses(self, w: np.ndarray) -> np.ndarray:
        """Masses, 0 for the anchor (interior points always have mass); kept while the rope's are."""
        key = (len(w), float(w[-1]), self.node_mass)  # (the interior points' inverse masses are 1/node_mass)
        last, m = self._masses
        if last != key:
            m = np.concatenate(([0.0], 1.0 / w[1:]))
            self._masses = (key, m)
        return m

    def _feet_hold(self, xn: np.ndarray, lam: np.ndarray, grip: float, mass: float, h: float) -> bool:
        """Whether the avatar's feet can take the pull the fixed-end projection needed (grip.py:
        the held projection fixes the avatar in both directions, so its weight counts too)."""
        d = xn[-2] - xn[-1]  # the rope pulls the avatar along its last segment
        length = abs(d)
        if length <= 0.0:
            return True
        pull = d / length * (float(lam[-1]) / (h * h))
        weight = mass * abs(self.ctx.space.gravity[1])
        return holds(pull, grip, weight)

    def pre_frame(self, dt: float) -> None:
        """The shape gate (shape_gate.py): only the points near a block or an object keep their
        collision shape in the space this frame (at its step, after anything moved from outside)."""
        gate = self.gate
        if gate.open:
            return
        if not self.ctx.options.gate_shapes:
            gate.open_up(self.ctx.space, self.shapes)
            return
        gate.update(self.ctx.space, self.shapes, self._x, self._summary(), dt, self.radius, self.ctx.blocks,
                    self.ctx.objects)

    def substeps_needed(self, dt: float) -> int:
        """Enough substeps that no point moves more than MAX_SPACINGS_PER_SUBSTEP spacings in one:
        past that the projection's start is so far from its answer that Newton stalls (a fast,
        fine chain at a low frame rate)."""
        speed = self._summary()[6] if self._v.size else 0.0
        need = speed * dt / (MAX_SPACINGS_PER_SUBSTEP * self.spacing)
        return int(min(math.ceil(need), MAX_SUBSTEPS)) if need > 1.0 else 1

    def _pending_gravity(self, h: float, gravity) -> np.ndarray:
        gx, gy = gravity
        key = (len(self._w), gx, gy, h, self._dynamic_anchor)
        if key == self._gravity_key and not self._dynamic_anchor:
            return self._gravity
        g = np.full(len(self._w), complex(gx, gy) * h)
        g[self._w == 0.0] = 0.0
        self._gravity_key, self._gravity = key, g
        if self._dynamic_anchor:
            # The anchor's body took gravity and its contacts' and joints' impulses this step
            # (a lever's pin cancels gravity): its pending velocity change is what it measured.
            va = self.anchor.velocity()
            g[0] = complex(va[0], va[1]) - self._anchor_v0
        return g

    # --- control --------------------------------------------------------------------
    @property
    def rest_length(self) -> float:
        return self._rest_total() + self._reel_pending

    def _rest_total(self) -> float:
        """The rest lengths' sum, kept while the rope keeps the same array (it is replaced, never
        changed in place)."""
        kept = self._rest_sum
        if kept[0] is not self.rest:
            kept = self._rest_sum = (self.rest, float(self.rest.sum()))
        return kept[1]

    def _reel_amount(self, length: float) -> float:
        return float(length) - self._rest_total()

    def _set_rest(self, length: float) -> None:
        delta = length - self._rest_total()
        if delta == 0.0:
            return
        self.rest_memo.clear()
        rest = self.rest.copy()
        rest[-1] += delta
        x, v = self._x, self._v
        changed = False
        # Reel in: fold the avatar-end point into its neighbour once its segment is short.
        while len(rest) > 1 and rest[-1] < 0.5 * self.spacing:
            rest[-2] += rest[-1]
            rest = rest[:-1]
            self._remove_node(len(self.bodies) - 1)
            x = np.concatenate((x[:-2], x[-1:]))
            v = np.concatenate((v[:-2], v[-1:]))
            changed = True
        # Reel out: pay out a new point next to the avatar once its segment is long.
        while rest[-1] > 1.5 * self.spacing:
            p0, p1 = x[-2], x[-1]
            f = min(self.spacing / max(abs(p1 - p0), 1e-9), 1.0)
            pos = p0 + f * (p1 - p0)
            vel = v[-2] + f * (v[-1] - v[-2])
            self._add_node(len(self.bodies), (pos.real, pos.imag), (vel.real, vel.imag))
            x = np.concatenate((x[:-1], [pos], x[-1:]))
            v = np.concatenate((v[:-1], [vel], v[-1:]))
            rest = np.concatenate((rest[:-1], [self.spacing, rest[-1] - self.spacing]))
            changed = True
        self.rest = rest
        if changed:
            self._rechoose()
            self._x, self._v = x, v

    def apply_params(self, params: Mapping[str, Any]) -> None:
        self._stiffness = float(params["rope.stiffness"])
        self._damping = float(params["rope.damping"])

    # --- state ------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        x = self._x.view(np.float64).reshape(-1, 2).copy()
        x[0] = self.anchor.world()
        av = self.ctx.avatar.position
        x[-1] = (av.x, av.y)
        return x

    def energy(self, gravity: float) -> float:
        x, v = self._x[1:-1], self._v[1:-1]
        kinetic = 0.5 * self.node_mass * float(np.sum(v.real ** 2 + v.imag ** 2))
        potential = self.node_mass * gravity * float(np.sum(x.imag))
        elastic = 0.0
        if self.compliant:
            stretch = np.abs(np.diff(self._x)) - self.rest
            elastic = 0.5 * float(np.sum(self._stiffness / self.rest * stretch * stretch))
        return kinetic + potential + elastic

    @property
    def length(self) -> float:
        """Length along the points as the last substep left them (the base class asks pymunk)."""
        x = self._x
        return float(np.abs(x[1:] - x[:-1]).sum())  # (np.diff's checks cost more than the sum)

    def fault(self) -> str | None:
        # Rope.fault's checks on the arrays this rope keeps anyway: every frame, so in one pass
        finite, lo_x, hi_x, lo_y, hi_y, length, vmax = self._summary()
        if not finite:
            return "non-finite rope state"
        x0, y0, x1, y1 = self.ctx.bounds
        if lo_x < x0 or hi_x > x1 or lo_y < y0 or hi_y > y1:
            return "rope left the level"
        if length > MAX_STRETCH * self.rest_length:
            return f"rope stretched beyond {MAX_STRETCH:g} times its rest length (blow-up)"
        if vmax > 1e3:
            return "rope speed above 1000 m/s (energy spike)"
        return None

    def _summary(self) -> tuple:
        """chain_solver.state_summary of the state the last substep left, kept while that state is
        the same arrays (the frame's fault check and the next frame's substep count share it)."""
        kept = self._summary_of
        if kept[0] is not self._x or kept[1] is not self._v:
            kept = self._summary_of = (self._x, self._v, chain_solver.state_summary(self._x, self._v))
        return kept[2]

    @property
    def body_count(self) -> int:
        return len(self.bodies)

    @property
    def constraint_count(self) -> int:
        return len(self.rest)

    def remove(self) -> None:
        for shape, body, inside in zip(self.shapes, self.bodies, self.gate.inside):
            if inside:
                self.ctx.space.remove(shape)
            self.ctx.space.remove(body)
        self.bodies.clear()
        self.shapes.clear()


class SpringRope(ChainRope):
    kind = "spring"

    def __init__(self, ctx, anchor, rest_length, params):
        super().__init__(ctx, anchor, rest_length, params)
        self.method = str(params.get("rope.spring_method", "xpbd"))


class RigidRope(ChainRope):
    kind = "rigid"
    radius_factor = 0.45  # balls about one spacing in diameter
    max_radius = 1.0
    compliant = False

