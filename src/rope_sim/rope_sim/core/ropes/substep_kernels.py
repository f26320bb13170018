"""A chain rope's whole common substep in one compiled call (ChainRope.post_substep's fast path).

The substep's numerical steps are each a kernel already (chain_kernels, motion_kernels,
contact); called one by one from Python, the calls and the arrays between them cost more than a
short chain's arithmetic. ``chain_substep`` runs them in sequence, with the same arithmetic as the
separate calls: the gravity prediction, the length projection, the swing restoration, the block
push-out's test against the rope's candidate blocks and the velocities. It stops early
(``RAW``) wherever the Python path has a decision to make: the projection did not converge or a
point left the candidate blocks' box. A point that touches a block takes the contact rounds
(``contact_rounds``, ChainRope._project's loop). At RAW the caller carries on from the raw
projection exactly as if it had made it itself. ``mirrored_substep`` wraps it with the reads and writes of the
bodies' state (body_mirror.gather, scatter), so the common substep is one call from Python.

The kernels it runs are called through their modules (``ck.gauss_newton``), so that its source run
as Python calls whatever those modules hold (tests/core/test_kernels.py records their inputs).
"""
from __future__ import annotations

import numpy as np

from ..jit import kernel
from . import body_mirror as bm
from . import chain_kernels as ck
from . import contact
from . import motion_kernels as mk
from .linalg_kernels import copy_into

DONE = 0  # the substep is finished: positions and velocities returned
RAW = 1  # only the first projection ran: the caller finishes the substep


@kernel
def lengths_within(z, rest, alpha_t, lam, tol):
    """Whether every segment is within ``tol`` of rest + α̃λ (chain_solver.lengths_converged, whose
    numpy ``abs`` of complex differences is the C library's hypot: so is ``np.hypot``, compiled or not)."""
    worst = 0.0
    for s in range(rest.shape[0]):
        d = abs(np.hypot(z[2 * s + 2] - z[2 * s], z[2 * s + 3] - z[2 * s + 1]) - rest[s] - alpha_t[s] * lam[s])
        if not d <= worst:  # (NaN propagates, as numpy's max)
            worst = d
    return worst < tol


@kernel
def contact_rounds(xr, w, rest, alpha_t, lam, iterations, tol, exact, reaim_max, rounds, share, other,
                   rad, movable, blocks, idx, box):
    """The rounds after a first projection whose result ``xr`` touched a candidate block
    (ChainRope._project's loop from its first push-out on): push out, project again from Gauss-
    Newton's ``share`` (from ``other`` once more if that did not converge), up to ``rounds`` rounds
    in all, the push-out last. ``lam`` is left as it was; the summed multipliers are returned.
    Returns (positions, multipliers, status, passes, converged, any round unconverged):
    RAW when the points left the candidate blocks' box (the caller looks the blocks up again)."""
    lam_w = lam.copy()
    xn = contact.push_out_kernel(xr, rad, movable, blocks[0], blocks[1], blocks[2], blocks[3], idx)[0]
    passes, converged, unsettled = 0, True, False
    for _ in range(rounds - 1):
        lam_in = lam_w.copy()
        x2, p2 = ck.gauss_newton(xn, w, rest, alpha_t, lam_w, iterations, tol, exact, share, reaim_max)
        conv = p2 < iterations or lengths_within(x2, rest, alpha_t, lam_w, tol)
        if not conv and exact == 0.0:
            lam2 = lam_in.copy()
            x3, p3 = ck.gauss_newton(xn, w, rest, alpha_t, lam2, iterations, tol, 0.0, other, reaim_max)
            if p3 < iterations or lengths_within(x3, rest, alpha_t, lam2, tol):
                x2, p2, conv = x3, p3, True
                copy_into(lam_w, lam2)
        passes, converged = p2, conv
        unsettled = unsettled or not conv
        count, lo_x, hi_x, lo_y, hi_y = mk.movable_bounds(x2, movable)
        if count == 0:
            return x2, lam_w, DONE, passes, converged, unsettled
        if not (box[0] <= lo_x and hi_x <= box[1] and box[2] <= lo_y and hi_y <= box[3]):
            return x2, lam_w, RAW, passes, converged, unsettled
        if idx.shape[0] == 0:
            return x2, lam_w, DONE, passes, converged, unsettled
        x4, touched = contact.push_out_kernel(x2, rad, movable, blocks[0], blocks[1], blocks[2], blocks[3], idx)
        if not touched:
            return x2, lam_w, DONE, passes, converged, unsettled
        xn = x4
    return xn, lam_w, DONE, passes, converged, unsettled


@kernel
def chain_substep(x, v, g, h, w, rest, alpha_t, lam, iterations, tol, exact, share, reaim_max, restore, m,
                  start, rad, movable, blocks, idx, box, b_h, damped, rounds, later_share, other_share):
    """One substep of a chain rope whose anchor is fixed, from the state pymunk left (complex
    positions ``x``, velocities ``v``). Returns (status, positions, velocities, passes, converged,
    first round's passes, any later round unconverged): at DONE the substep's, with ``lam`` the
    summed multipliers; at RAW the first projection's positions, ``v`` itself and ``lam`` its
    multipliers.

    ``g`` the pending velocity change per point (its gravity), ``start`` where the substep began,
    ``restore`` whether the swing restoration acts if this projection converges, ``blocks`` (4, k)
    the level's blocks (x0, y0, x1, y1 rows) with ``idx`` the candidate ones and ``box`` (lo x,
    hi x, lo y, hi y) the box the movable points must stay in for those to be all (an empty box:
    no blocks), ``damped`` whether ``b_h`` (h·b per segment) damps the velocities; ``rounds``,
    ``later_share``, ``other_share``: contact_rounds' when a point touches a block."""
    xf, gf, vf = x.view(np.float64), g.view(np.float64), v.view(np.float64)
    xp = np.empty_like(xf)
    for i in range(xf.shape[0] // 2):  # as x + g·h with complex g and real h
        xp[2 * i] = xf[2 * i] + (gf[2 * i] * h - gf[2 * i + 1] * 0.0)
        xp[2 * i + 1] = xf[2 * i + 1] + (gf[2 * i] * 0.0 + gf[2 * i + 1] * h)
    xn, passes = ck.gauss_newton(xp, w, rest, alpha_t, lam, iterations, tol, exact, share, reaim_max)
    first = passes
    converged = passes < iterations or lengths_within(xn, rest, alpha_t, lam, tol)
    if not converged:
        return RAW, xn.view(np.complex128), v, passes, converged, first, False
    xr = xn
    unsettled = False
    if restore:
        xr = mk.restore_swing(xn, start.view(np.float64), vf, m, h)[0]
    if box[0] <= box[1]:  # the level has blocks
        count, lo_x, hi_x, lo_y, hi_y = mk.movable_bounds(xr, movable)
        if count > 0:
            if not (box[0] <= lo_x and hi_x <= box[1] and box[2] <= lo_y and hi_y <= box[3]):
                return RAW, xn.view(np.complex128), v, passes, converged, first, False
            if idx.shape[0] > 0:
                touched = contact.push_out_kernel(xr, rad, movable, blocks[0], blocks[1], blocks[2], blocks[3], idx)[1]
                if touched:
                    xc, lam_c, status, passes, converged, unsettled = contact_rounds(
                        xr, w, rest, alpha_t, lam, iterations, tol, exact, reaim_max, rounds, later_share,
                        other_share, rad, movable, blocks, idx, box)
                    if status == RAW:
                        return RAW, xn.view(np.complex128), v, first, True, first, False
                    copy_into(lam, lam_c)
                    xr = xc
    vn = mk.projected_velocities(vf, xr, xp, w, h, b_h, damped)
    return DONE, xr.view(np.complex128), vn.view(np.complex128), passes, converged, first, unsettled


@kernel
def mirrored_substep(memory, slots, anchor_z, anchor_v, x, v, settle_speed, settle_exact, xn, vn, g, h, w,
                     rest, alpha_t, lam, iterations, tol, share, reaim_max, restore, start, rad, movable, blocks,
                     idx, box, b_h, damped, rounds, later_share, other_share, stiffness, compliant):
    """``chain_substep`` from the bodies to the bodies, in one call: reads the state into ``x``,
    ``v`` (body_mirror.gather, ``memory`` and ``slots`` as BodyMirror keeps them), solves the
    substep, the settling projection (``exact`` = ``settle_exact``) when the avatar end is slower
    than ``settle_speed``, with the point masses made from ``w`` when ``restore``, and leaves its
    positions and velocities in ``xn``, ``vn`` (at RAW: the first projection's and ``v``). At
    DONE it also writes them into the bodies and finds the end tensions and the result's
    ``motion_kernels.state_summary``.
    Returns (status, settling, passes, converged, first round's passes, any later round
    unconverged, anchor end tension, avatar end tension, summary); the tensions are 0 and the
    summary is not the result's unless DONE. Writing into arrays the caller made, rather than
    returning new ones, spares numba making Python arrays of them."""
    bm.gather(memory, slots, anchor_z, anchor_v, x, v)
    end = v[v.shape[0] - 1]
    settling = np.hypot(end.real, end.imag) < settle_speed  # (numpy's abs of a complex: the C hypot)
    exact = settle_exact if settling else 0.0
    m = np.ones(1)
    if restore:  # (ChainRope._point_masses: 0 for the anchor)
        m = np.empty(w.shape[0])
        m[0] = 0.0
        for i in range(1, w.shape[0]):
            m[i] = 1.0 / w[i]
    status, xr, vr, passes, converged, first, unsettled = chain_substep(
        x, v, g, h, w, rest, alpha_t, lam, iterations, tol, exact, share, reaim_max, restore, m, start, rad,
        movable, blocks, idx, box, b_h, damped, rounds, later_share, other_share)
    for i in range(xn.shape[0]):  # (a loop: copy_into is compiled for float arrays, by other jobs too)
        xn[i] = xr[i]
        vn[i] = vr[i]
    if status != DONE:
        return status, settling, passes, converged, first, unsettled, 0.0, 0.0, (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    bm.scatter(memory, slots, xn, vn)
    tension_a, tension_b = end_tensions(xn, lam, rest, stiffness, h, compliant)
    summary = mk.state_summary(xn.view(np.float64), vn.view(np.float64))
    return status, settling, passes, converged, first, unsettled, tension_a, tension_b, summary


@kernel
def end_tensions(z, lam, rest, stiffness, h, compliant):
    """(anchor end, avatar end) tension of a chain: EA·strain of its end segments when
    ``compliant`` (never negative), else the end multipliers / h²."""
    if not compliant:
        return lam[0] / (h * h), lam[-1] / (h * h)
    n = rest.shape[0]
    r0, r1 = rest[0], rest[n - 1]
    d0 = z[1] - z[0]
    d1 = z[n] - z[n - 1]
    s0 = np.hypot(d0.real, d0.imag) - r0
    s1 = np.hypot(d1.real, d1.imag) - r1
    # (as Python's max(s, 0.0): a NaN stretch stays NaN)
    return stiffness * (0.0 if 0.0 > s0 else s0) / r0, stiffness * (0.0 if 0.0 > s1 else s1) / r1
