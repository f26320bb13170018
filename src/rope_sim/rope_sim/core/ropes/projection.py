"""The straight rope's projections: functions of points (complex x + iy) and scalars.

The moving segment (last fixed point -> avatar) is one one-sided segment of the chain solver;
these are its special cases as scalar kernels (jit.py: compiled, or plain Python with
ROPE_SIM_JIT=0; two points do not pay for numpy's call overhead), plus the whole polyline as one
constraint when fixed points ride on moving bodies. Each runs the same passes and stopping rules
as chain_solver's project / project_closest (a test compares them with the numpy results).
``lam`` is the multiplier array, updated in place as the chain solver's is.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import corners
from ..jit import kernel
from . import chain_solver, wrap
from .coupling import bodies_inverse_mass
from .grip import holds_sideways

# SHAKE only while the segment turns less than ~2.6 degrees in a substep: its correction is not
# along the segment, so it moves the avatar sideways by up to L·θ²/2, an area the sweep never saw
SHAKE_MIN_COS = 0.999


@kernel
def closest_pinned(q: complex, a: complex, w1: float, rest: float, alpha_t: float, lam: float,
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


@kernel
def project_pinned(q: complex, a: complex, a_start: complex | None, w1: float, rest: float,
                   alpha_t: float, lam: float, iterations: int, tol: float, shake_passes: int,
                   shake_stall: float) -> tuple[complex, bool, int, float]:
    """``chain_solver.project`` (SHAKE, then the closest point) for one one-sided segment from a
    static point ``q`` to the avatar at ``a`` (inverse mass ``w1``), which started the substep at
    ``a_start`` (None: unknown). ``shake_passes``, ``shake_stall``: chain_solver's SHAKE_PASSES
    and SHAKE_STALL (arguments, as a compiled kernel would keep a cached copy of another module's
    constants). Returns (avatar position, active, passes, multiplier).
    """
    if a_start is None:
        return closest_pinned(q, a, w1, rest, alpha_t, lam, iterations, tol)
    lam0, a0 = lam, a
    d0 = a_start - q
    n0 = d0 / max(abs(d0), 1e-12)
    shake = min(iterations, shake_passes)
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
        if passes == shake or worst > shake_stall * last:
            break
        last = worst
        c = (d / length * n0.conjugate()).real
        diag = w1 * c + alpha_t
        if c < SHAKE_MIN_COS or diag <= 0.0:  # the start direction does not fit: closest point
            return closest_pinned(q, a0, w1, rest, alpha_t, lam0, iterations, tol)
        new = max(lam + r / diag, 0.0)
        a -= w1 * n0 * (new - lam)
        lam = new
    if passes >= iterations:
        return a, True, passes, lam
    # the closest point from SHAKE's iterate, SHAKE's compliance stretch taken into the rest length
    a, active, more, lam_c = closest_pinned(q, a, w1, rest + alpha_t * lam, alpha_t, 0.0, iterations - passes, tol)
    return a, active, passes + more, lam + lam_c


def project_grounded(z, w, rest: float, alpha_t: float, lam, iterations: int, tol: float, grip_h2: float):
    """The moving segment while the avatar stands on the ground: its feet hold it sideways.

    The avatar may move only vertically, the other end takes the rest, and the result holds if
    the sideways pull stays within the feet's grip (grip.py): ``grip_h2`` = grip · h² (N·s², the
    multiplier's units). Returns (z, active, passes), or None when the grip does not hold or
    there is nothing to move: the usual projection then slides it.
    """
    if grip_h2 <= 0.0:
        return None
    held, q, a, total, passes = grounded_kernel(complex(z[0]), complex(z[1]), float(w[0]), float(w[1]), rest,
                                                alpha_t, float(lam[0]), iterations, tol, grip_h2)
    if not held:
        return None
    lam[0] = total
    return np.array((q, a)), np.ones(1, dtype=bool), passes


@kernel
def grounded_kernel(q: complex, a: complex, w0: float, w1: float, rest: float, alpha_t: float, total: float,
                    iterations: int, tol: float, grip_h2: float) -> tuple[bool, complex, complex, float, int]:
    """project_grounded's scalar Newton on the one multiplier (closest point): (held, fixed end,
    avatar, multiplier, passes); held is False when there is nothing to hold or the grip fails."""
    n = 0j
    passes = 0
    for passes in range(iterations + 1):
        d = a - q
        length = abs(d)
        if length < 1e-12:
            return False, q, a, total, passes
        n = d / length
        r = length - rest - alpha_t * total
        if r <= 0.0 and total <= 0.0:  # slack: nothing to hold
            return False, q, a, total, passes
        if abs(r) < tol:
            break
        if passes == iterations:  # not converged: the feet's hold is not a solution here
            return False, q, a, total, passes
        k = w0 + w1 * n.imag * n.imag + alpha_t
        if k <= 1e-12 * (w0 + w1):  # a static end and a level rope: the feet cannot take it up
            return False, q, a, total, passes
        new = max(total + r / k, 0.0)
        dl, total = new - total, new
        q += w0 * n * dl
        a -= 1j * w1 * n.imag * dl
    return holds_sideways(total * n.real, grip_h2), q, a, total, passes


def warm_up() -> None:
    """Compile, or load from numba's cache, the kernels above with the argument types of the
    straight rope's calls (a different type would compile a second specialization on the first
    frame instead)."""
    for start in (0.5 - 0.5j, None):
        project_pinned(0j, 0.6 - 0.5j, start, 0.2, 0.7, 1e-4, 0.0, 10, 1e-9, chain_solver.SHAKE_PASSES,
                       chain_solver.SHAKE_STALL)
    project_grounded((0j, 0.6 - 0.5j), (0.0, 0.2), 0.7, 1e-4, np.zeros(1), 10, 1e-9, 1.0)
    holds_sideways(0.0, 1.0)
    corners.warm_up()
    wrap.warm_up()


# --- the whole polyline as one constraint (fixed points on moving bodies) ---------------------

class Rigids(NamedTuple):
    """The dynamic bodies that carry fixed points of the rope, as arrays."""

    owner: np.ndarray  # (k,) which body carries each fixed point; -1: none (static or kinematic)
    on: np.ndarray  # (k,) owner >= 0
    inv_m: np.ndarray  # (nb,) 1 / mass
    inv_i: np.ndarray  # (nb,) 1 / moment (0: does not turn)
    cog: np.ndarray  # (nb,) complex: the centres of gravity before the projection
    r0: np.ndarray  # (k,) complex: each carried fixed point from its body's centre of gravity


def rigids(fixed: np.ndarray, owner: np.ndarray, inv_m: np.ndarray, inv_i: np.ndarray, cog: np.ndarray) -> Rigids:
    on = owner >= 0
    r0 = np.zeros(len(fixed), dtype=complex)
    r0[on] = fixed[on] - cog[owner[on]]
    return Rigids(owner, on, inv_m, inv_i, cog, r0)


class GeneralResult(NamedTuple):
    z_av: complex  # the avatar's new position
    dc: np.ndarray  # (nb,) complex: how far each body's centre of gravity moved
    dth: np.ndarray  # (nb,) how far each body turned, rad
    passes: int
    active: bool  # taut (a slack rope neither pushes nor damps)
    z: np.ndarray  # the polyline's points, the avatar last
    g: np.ndarray  # dC/dz of every point (C: the polyline's length)


def _geometry(fixed, rb: Rigids, dc, dth, z_av):
    """The polyline's points with the bodies moved by ``dc`` and turned by ``dth``, its length,
    and the length's gradient at every point."""
    pts = fixed.copy()
    if len(rb.inv_m):
        o = rb.owner[rb.on]
        pts[rb.on] = rb.cog[o] + dc[o] + np.exp(1j * dth[o]) * rb.r0[rb.on]
    z = np.append(pts, z_av)
    d = z[1:] - z[:-1]
    ln = np.maximum(np.abs(d), 1e-12)
    n = d / ln
    g = np.append(0j, n) - np.append(n, 0j)  # dC/dz of every point
    return z, float(ln.sum()), g


def body_grads(rb: Rigids, z, g, dc):
    """Each body's share of the gradient ``g``: linear (summed) and angular (r × g summed)."""
    nb = len(rb.inv_m)
    gl = np.zeros(nb, dtype=complex)
    ga = np.zeros(nb)
    if nb:
        o = rb.owner[rb.on]
        r = z[:-1][rb.on] - (rb.cog + dc)[o]
        np.add.at(gl, o, g[:-1][rb.on])
        np.add.at(ga, o, (r.conj() * g[:-1][rb.on]).imag)  # r × g
    return gl, ga


def project_general(fixed, rb: Rigids, a0: complex, w_av: float, total_rest: float, alpha: float,
                    lam, iterations: int, tol: float, grip_h2: float) -> GeneralResult:
    """The polyline ``fixed`` -> avatar at ``a0`` as one unilateral constraint, sum of lengths
    <= ``total_rest``: scalar Newton on its one multiplier, every body moved by its effective
    inverse mass (coupling.py). An avatar on the ground first holds its place sideways (as in
    project_grounded); if its feet cannot take the pull, the solve starts again with it free."""
    lam_in = float(lam[0])
    out = None
    for hold in ((True, False) if grip_h2 > 0.0 else (False,)):
        lam[0] = lam_in
        out = _solve_general(fixed, rb, a0, w_av, total_rest, alpha, lam, iterations, tol, hold)
        if not hold or not out.active:  # (slack: there is nothing to hold)
            break
        if out.passes < iterations and holds_sideways(lam[0] * out.g[-1].real, grip_h2):
            break  # the feet hold: keep it
    return out


def _solve_general(fixed, rb: Rigids, a0: complex, w_av: float, total_rest: float, alpha: float,
                   lam, iterations: int, tol: float, hold: bool) -> GeneralResult:
    """project_general's Newton iteration, the avatar moving only vertically if ``hold``."""
    nb = len(rb.inv_m)
    dc = np.zeros(nb, dtype=complex)
    dth = np.zeros(nb)
    z_av = a0
    done = iterations
    active = False
    z, total, g = _geometry(fixed, rb, dc, dth, z_av)
    for passes in range(iterations):
        r = total - total_rest - alpha * lam[0]
        active = r > 0.0 or lam[0] > 0.0
        if not active or abs(r) < tol:
            done = passes
            break
        gl, ga = body_grads(rb, z, g, dc)
        move_av = 1j * g[-1].imag if hold else g[-1]  # the avatar's direction of motion
        wsum = w_av * float((g[-1].conj() * move_av).real)
        wsum += bodies_inverse_mass(rb.inv_m, rb.inv_i, gl, ga)
        dlam = r / (wsum + alpha)
        new = max(lam[0] + dlam, 0.0)
        dlam = new - lam[0]
        lam[0] = new
        z_av = z_av - w_av * move_av * dlam
        dc -= rb.inv_m * gl * dlam
        dth -= rb.inv_i * ga * dlam
        z, total, g = _geometry(fixed, rb, dc, dth, z_av)
    return GeneralResult(z_av, dc, dth, done, active, z, g)


def damp_general(rb: Rigids, res: GeneralResult, vel, v_av: complex, vb, wb, w_av: float, b_h: float):
    """Implicit damping of the whole rope's stretch rate (chain_solver.damp for one constraint).
    ``vel``: every fixed point's velocity (the kinematic bodies' too); ``vb``, ``wb``: the
    dynamic bodies' velocities after the projection, changed in place; ``b_h`` = h · b / rest.
    Returns the avatar's velocity."""
    z, g, dc = res.z, res.g, res.dc
    gl, ga = body_grads(rb, z, g, dc)
    if len(rb.inv_m):
        o = rb.owner[rb.on]
        rr = z[:-1][rb.on] - (rb.cog + dc)[o]
        vel[rb.on] = vb[o] + 1j * wb[o] * rr
    u = float(np.sum((g[:-1].conj() * vel).real)) + float((g[-1].conj() * v_av).real)
    wsum = w_av + bodies_inverse_mass(rb.inv_m, rb.inv_i, gl, ga)
    mu = u / (wsum + 1.0 / b_h)
    vb -= rb.inv_m * gl * mu
    wb -= rb.inv_i * ga * mu
    return v_av - w_av * g[-1] * mu
