"""Exact length projection of a chain of point masses, in numpy.

Why a direct solve: a chain under a heavy end mass is the worst case for the
iterative (Gauss-Seidel / Jacobi) solvers of game engines: their error decays
with the mass ratio and the node count, so a PinJoint chain stretches by
hundreds of percent at 60 Hz whatever the iteration count. The distance
constraints of a chain couple only neighbours, so the Newton system of the
whole chain, J·W·Jᵀ (+ compliance), is tridiagonal and symmetric positive
definite: LAPACK ``dptsv`` solves it exactly in O(n).

With compliance (XPBD, Macklin et al. 2016) the same projection gives springs
whose stiffness does not depend on the time step or the iteration count, and
which stay stable at any stiffness: a stiff spring is just a constraint.
Repeating the projection with the gradients at the current iterate
(Gauss-Newton) treats the transverse ("geometric stiffness") direction
implicitly as well, which keeps long taut chains stable where a single
linearisation is not. Gauss-Newton converges only linearly, and slowly once a
substep moves the points by a good part of their spacing (long, fine chains:
200 points needed ~46 passes); so after GAUSS_NEWTON_PASSES unconverged passes
the projection switches to full Newton on the KKT system, geometric stiffness
included (a banded solve in segment space, quadratic convergence: ~7 passes at 200 points).

Swing energy: the closest-point projection loses a little of the swing every substep; the
straight rope's segment is projected along its start direction instead (SHAKE, ``project`` with
``z_start``) and a chain is turned about its anchor afterwards to keep its angular momentum
(``restore_swing``). A near-static Gauss-Newton result is re-aimed once onto the true closest
point (``_gauss_newton``). The README's rope section has the reasons and the measurements.

Chains use two-sided segments: a segment keeps its length both ways, but the
joints are free hinges, so the chain as a whole folds instead of pushing (as a
real chain does). Keeping every segment in the system keeps the Newton
iteration convergent: with one-sided segments the active set flips between
passes and a 24-point chain under a 100:1 end mass stretched by 20 % at 8
substeps x 2 passes, against 1e-6 two-sided (measured). The single-segment
straight rope is one-sided: a slack straight rope must not push.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

_dptsv_lapack = lapack.dptsv


GAUSS_NEWTON_PASSES = 12  # cheap passes first; full Newton after that many unconverged ones
# A near-static chain (converged in this many passes) is re-aimed once so it rests on its true
# equilibrium (catenary deviation 1.1e-4 -> 1.2e-6 m at 60 Hz x 4 substeps); re-aiming every substep
# restarts their passes: 4x the full-Newton calls in the default scene (678 against 166 in
# 900 frames), and 2 passes instead of 1 still cost 13 % more passes, for no visible gain
REAIM_MAX_PASSES = 1


def _dptsv(d: np.ndarray, e: np.ndarray, b: np.ndarray):
    """LAPACK's SPD tridiagonal solve; one segment (which LAPACK's wrapper refuses) in closed form."""
    if d.shape[0] == 1:
        return d, e, b / d, 0
    return _dptsv_lapack(d, e, b)


SHAKE_PASSES = 8  # Newton along the start directions converges quadratically: ~3 passes
SHAKE_MIN_COS = 0.2  # a segment turned further than ~78 degrees in one substep: closest point
SHAKE_STALL = 0.25  # a pass that shrinks the residual less than this much ends SHAKE


def project(z: np.ndarray, w: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray,
            lam: np.ndarray, iterations: int, tol: float,
            unilateral: bool = False, z_start: np.ndarray | None = None,
            min_cos: float = SHAKE_MIN_COS) -> tuple[np.ndarray, np.ndarray, int]:
    """Project predicted positions onto the length constraints, along the substep's start directions.

    With ``z_start`` (positions at the start of the substep) the corrections act along the
    segments' directions there, not at the corrected positions: this is SHAKE (Ryckaert et al.
    1977), the constrained Verlet step, which is symplectic and second order. The closest-point
    projection of position-based dynamics (directions at the result) removes a little of the
    swing's speed every substep: an undamped 6 m pendulum at 240 Hz lost 44 % of its energy in
    60 s that way, against 0.25 % with SHAKE (no drift, only the half-step velocity's offset;
    measured in a numpy model of the one pendulum).

    SHAKE's equations need not have an exact solution: a taut, nearly straight chain whose
    light points may move only along their old segments stalled at ~1e-6 m, a few 1e-6 of the
    spacing (measured; a least-squares solve found no better, 5e-7 m). So SHAKE runs while it converges, and
    the closest-point projection (``project_closest``) finishes from its iterate: a correction
    that small removes no measurable energy. If a segment turned too far in one substep (its
    cosine below ``min_cos``) or the solve breaks down, the closest-point projection starts over
    from ``z``.
    """
    if z_start is None or z_start.shape != z.shape:
        return project_closest(z, w, rest, alpha_t, lam, iterations, tol, unilateral)
    lam0 = lam.copy()
    out = _project_shake(z, z_start, w, rest, alpha_t, lam, min(iterations, SHAKE_PASSES), tol, unilateral,
                         min_cos)
    if out is None:  # broke down: the closest point from the prediction, with the whole budget
        lam[:] = lam0
        return project_closest(z, w, rest, alpha_t, lam, iterations, tol, unilateral)
    zs, active, passes, converged = out
    if converged or passes >= iterations:
        return zs, active, passes
    # the closest point from SHAKE's iterate: its own multipliers, SHAKE's compliance stretch
    # taken into the rest lengths (the residual stays length − rest − α̃·(λ_shake + λ))
    lam_c = np.zeros_like(lam)
    zc, active, more = project_closest(zs, w, rest + alpha_t * lam, alpha_t, lam_c, iterations - passes, tol,
                                       unilateral)
    lam += lam_c
    return zc, active, passes + more


def _project_shake(z, z_start, w, rest, alpha_t, lam, iterations, tol, unilateral, min_cos):
    """Newton on the multipliers with the corrections along the start directions n0.

    Row k of the Jacobian couples λ_{k-1}, λ_k, λ_{k+1} through the current direction n_k and
    the fixed n0's: a non-symmetric tridiagonal system (LAPACK ``dgtsv``). Returns
    (z, active, passes, converged), stopping early once a pass stalls (see ``project``), or
    None when the start directions do not fit the step or the solve breaks down.
    """
    d0 = z_start[1:] - z_start[:-1]
    n0 = d0 / np.maximum(np.abs(d0), 1e-12)
    wa, wb, wm = w[:-1], w[1:], w[1:-1]
    wab = wa + wb
    z = z.copy()
    active = np.ones(rest.shape, dtype=bool)
    last = np.inf
    for passes in range(iterations + 1):
        d = z[1:] - z[:-1]
        length = np.maximum(np.abs(d), 1e-12)
        n = d / length
        r = length - rest - alpha_t * lam
        if unilateral:
            active = (r > 0.0) | (lam > 0.0)
            if not active.any():
                return z, active, passes, True
            r = np.where(active, r, 0.0)
        worst = float(np.abs(r).max())
        if worst < tol:
            return z, active, passes, True
        if passes == iterations or worst > SHAKE_STALL * last:
            return z, active, passes, False
        last = worst
        c = (n * n0.conj()).real
        if c.min() < min_cos:
            return None
        diag = wab * c + alpha_t
        if len(rest) == 1:
            if diag[0] <= 0.0:
                return None
            dlam = r / diag
        else:
            sub = -wm * (n[1:] * n0[:-1].conj()).real
            sup = -wm * (n[:-1] * n0[1:].conj()).real
            if unilateral:
                diag = np.where(active, diag, 1.0)
                sub = np.where(active[1:] & active[:-1], sub, 0.0)
                sup = np.where(active[:-1] & active[1:], sup, 0.0)
            _, _, _, dlam, info = _dgtsv(sub, diag, sup, r)
            if info != 0 or not np.isfinite(dlam).all():
                return None
        _apply(z, lam, dlam, n0, wa, wb, unilateral)
    return z, active, iterations, False


def _apply(z, lam, dlam, dirs, wa, wb, unilateral) -> None:
    """Add ``dlam`` to the multipliers (kept ≥ 0 when unilateral) and move the points along
    ``dirs`` by it: node k by +w_k·dir_k·Δλ_k, node k+1 by −w_{k+1}·dir_k·Δλ_k. In place."""
    if unilateral:
        new = np.maximum(lam + dlam, 0.0)
        dlam = new - lam
        lam[:] = new
    else:
        lam += dlam
    imp = dirs * dlam
    z[:-1] += wa * imp
    z[1:] -= wb * imp


_dgtsv = lapack.dgtsv


def project_closest(z: np.ndarray, w: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray,
                    lam: np.ndarray, iterations: int, tol: float,
                    unilateral: bool = False, exact: float = 0.0,
                    gn_passes: int = GAUSS_NEWTON_PASSES) -> tuple[np.ndarray, np.ndarray, int]:
    """Project node positions ``z`` onto the chain's length constraints (closest point).

    Positions are complex numbers x + iy (n+1,): half the numpy calls of an
    (n, 2) array, which is what costs at these sizes. ``w`` (n+1,) inverse
    masses (0 = fixed), ``rest`` (n,) segment rest lengths, ``alpha_t`` (n,)
    compliance / h² per segment (0 = inextensible), ``lam`` (n,) accumulated
    multipliers of this substep (tension·h², updated in place). Stops after
    ``iterations`` Newton passes or once every segment's residual is below
    ``tol`` (metres). ``unilateral`` segments act only while stretched or
    carrying tension. ``exact`` > 0 (metres; two-sided chains): solve to the true closest
    point, within that distance, by full Newton (a settling rope). ``gn_passes``: Gauss-Newton
    passes before full Newton (two-sided chains; see ``gauss_newton_share``). Returns (z,
    active mask, passes used).

    No warm start from the previous substep's multipliers: applied along this substep's
    directions they move a light point at a kink by w·λ·(kink angle), centimetres to metres
    (w·λ = 1.3 m for a 1 g point at 75 N), and the iteration then finds a folded chain
    (measured: the default scene's rope tore out to its maximum length within 20 frames).
    """
    if not unilateral and len(rest) > 1:
        return _gauss_newton(z, w, rest, alpha_t, lam, iterations, tol, exact, gn_passes)
    # one-sided segments (the straight rope), or a single segment: plain Gauss-Newton
    wa, wb, wm = w[:-1], w[1:], w[1:-1]
    diag0 = wa + wb + alpha_t
    active = np.ones(rest.shape, dtype=bool)
    z = z.copy()
    for passes in range(iterations):
        d = z[1:] - z[:-1]
        length = np.maximum(np.abs(d), 1e-12)
        n = d / length
        # Residual of "stretch = compliance · force"; positive means too long.
        r = length - rest - alpha_t * lam
        diag = diag0
        off = -wm * (n[:-1] * n[1:].conj()).real
        if unilateral:
            active = (r > 0.0) | (lam > 0.0)
            if not active.any():
                return z, active, passes
            r = np.where(active, r, 0.0)
            diag = np.where(active, diag0, 1.0)
            off = np.where(active[:-1] & active[1:], off, 0.0)
        if abs(r).max() < tol:
            return z, active, passes
        _, _, dlam, info = _dptsv(diag, off, r)
        if info != 0:  # not positive definite: cannot happen with w > 0 somewhere; be safe
            dlam = r / diag
        _apply(z, lam, dlam, n, wa, wb, unilateral)
    return z, active, iterations


def gauss_newton_share(iterations: int, gn_passes: int = GAUSS_NEWTON_PASSES) -> int:
    """Gauss-Newton passes before full Newton takes over, of a budget of ``iterations``.

    A small budget is shared: at most half of it goes to Gauss-Newton, so the quadratic full
    Newton gets the rest (2 substeps x 10 passes left a rigid rope stretched by 1.9 %).
    """
    return min(gn_passes, max(2, iterations // 2))


def _gauss_newton(z, w, rest, alpha_t, lam, iterations, tol, exact=0.0, gn_passes=GAUSS_NEWTON_PASSES):
    """``project_closest`` for a two-sided chain: the same passes with fewer numpy calls.

    (This loop is most of a substep's cost: every call saved is ~0.5 µs a pass.)
    """
    wa, wb = w[:-1], w[1:]
    neg_wm = -w[1:-1]
    diag = wa + wb + alpha_t
    compliant = bool(alpha_t.any())
    target = rest + alpha_t * lam if compliant else rest  # length each segment should have
    z_pred = z
    z = z.copy()
    reaims = 1
    switch = gauss_newton_share(iterations, gn_passes)
    if exact:
        # The closest point itself, by full Newton until the lengths and the closest point's
        # condition both hold. A Gauss-Newton result is off the closest point, and in a nearly
        # static chain that offset acts as a force: a hanging spring rope nudged 1e-9 m sideways
        # held 0.85 of the avatar's weight, its light points buzzing at 0.7 m/s (measured).
        # ``exact`` is how far (m) the result may be off the closest point: a displacement off by
        # e each substep is a force m·e/h², so it scales with h² (a fixed 1e-6 of the spacing
        # left a catenary 4.8e-6 of its sag off at 240 Hz x 4)
        return _kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations, tol, 0, stationary=exact)
    tol2 = tol * tol
    for passes in range(iterations):
        d = z[1:] - z[:-1]
        length = np.abs(d)
        r = length - target
        # Σr² < tol² implies every |r| < tol (one call, against two for the max)
        if float(np.dot(r, r)) < tol2:
            if not reaims or passes > REAIM_MAX_PASSES:
                return z, np.ones(rest.shape, dtype=bool), passes
            # Converged in length, but each pass pushed along its own iterate's directions, so
            # z is not quite the closest point. Re-aim: the whole multiplier from the prediction
            # along the final directions (the closest point's condition), then project again.
            reaims -= 1
            n = d / np.maximum(length, 1e-12)
            imp = n * lam
            z = z_pred.copy()
            z[:-1] += wa * imp
            z[1:] -= wb * imp
            d = z[1:] - z[:-1]
            length = np.abs(d)
            r = length - target
            if float(np.dot(r, r)) < tol2:
                return z, np.ones(rest.shape, dtype=bool), passes
        # (switching as soon as a pass converges slowly measured 8 % slower at 4 substeps)
        if passes == switch:
            return _kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations - passes, tol, passes)
        n = d / np.maximum(length, 1e-12, out=length)
        off = (n[:-1] * n[1:].conj()).real
        off *= neg_wm
        _, _, dlam, info = _dptsv_lapack(diag, off, r)
        if info != 0:  # not positive definite: cannot happen with w > 0 somewhere; be safe
            dlam = r / diag
        lam += dlam
        if compliant:
            target = target + alpha_t * dlam
        imp = n * dlam
        z[:-1] += wa * imp
        z[1:] -= wb * imp
    return z, np.ones(rest.shape, dtype=bool), iterations


def lengths_converged(z: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray, lam: np.ndarray, tol: float) -> bool:
    """Whether every segment of ``z`` is within ``tol`` of its length (rest + compliance · force)."""
    return bool(np.abs(np.abs(z[1:] - z[:-1]) - rest - alpha_t * lam).max() < tol)


_dpbsv = lapack.dpbsv
_NO_BEND = 1e250  # 1/(geometric stiffness) of a segment without tension: no transverse coupling


def _kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations, tol, passes, stationary=0.0):
    """Full Newton on  M(x − x*) + Jᵀλ = 0,  C(x) − α̃λ = 0  with the Hessian M + Σλ∇²C.

    For a segment ∇²C is (I − n·nᵀ)/l = t·tᵀ/l on its two nodes (t ⊥ n): the geometric
    stiffness that Gauss-Newton leaves out, rank one per segment. With a transverse multiplier
    μ = (λ/l)·T·dx per segment beside dλ, the nodes drop out (M is diagonal) and what is left
    is a system in segment space, (J; T)·W·(J; T)ᵀ + diag(α̃, l/λ), block tridiagonal in 2×2
    blocks and positive definite while every λ ≥ 0: a banded Cholesky (LAPACK ``dpbsv``,
    3 sub-diagonals) on 2n unknowns, the same Newton step as the full (x, y, λ) system solved
    by banded LU on 3n + 2 unknowns, at 0.61-0.70 of its cost a call (measured on recorded calls).
    A compressed segment (λ < 0) makes it indefinite: its geometric stiffness is then dropped
    (a Gauss-Newton direction for that segment). Fixed nodes (w = 0) do not move. A step that
    does not reduce the residual is halved (a simple line search).
    """
    n = len(rest)
    fixed = np.flatnonzero(w == 0.0)
    mass = 1.0 / np.where(w == 0.0, np.inf, w)  # (fixed nodes: 0)
    wsum = w[:-1] + w[1:]
    diag_l = wsum + alpha_t
    neg_wm = -w[1:-1]
    ab = np.zeros((4, 2 * n), order="F")  # lower band storage, unknowns dλ0, μ0, dλ1, μ1, ...
    rhs = np.empty(2 * n)

    def residual(zc, lc):
        d = zc[1:] - zc[:-1]
        length = np.maximum(np.abs(d), 1e-12)
        nv = d / length
        g = mass * (zc - z_pred)
        f = nv * lc
        g[:-1] -= f
        g[1:] += f
        g[fixed] = 0.0
        r = length - rest - alpha_t * lc
        return length, nv, g, r, float(abs(r).max() + abs(g).max())

    length, nv, g, rc, size = residual(z, lam)
    wmax = float(w.max())
    for k in range(iterations):
        # (``stationary`` > 0: the closest point's condition too, as a displacement W·g, metres)
        if abs(rc).max() < tol and (not stationary or float(np.abs(g).max()) * wmax < stationary):
            return z, np.ones(n, dtype=bool), passes + k
        q = nv[:-1] * nv[1:].conj()  # cos + i·sin of each joint's angle
        qr = q.real * neg_wm
        qi = q.imag * neg_wm
        u = w * g
        p = nv.conj() * (u[1:] - u[:-1])  # (J·W·g, T·W·g) per segment
        rhs[0::2] = rc - p.real
        rhs[1::2] = -p.imag
        geo = lam / length
        for clamp in (False, True):
            if clamp:  # indefinite: drop the compressed segments' (negative) geometric stiffness
                geo = np.maximum(geo, 0.0)
            ab[0, 0::2] = diag_l
            ab[0, 1::2] = wsum + 1.0 / np.where(np.abs(geo) < 1.0 / _NO_BEND, 1.0 / _NO_BEND, geo)
            ab[1, 0::2] = 0.0
            ab[1, 1:-1:2] = -qi  # dλ_{s+1} – μ_s
            ab[2, 0:-2:2] = qr  # dλ_{s+1} – dλ_s
            ab[2, 1:-2:2] = qr  # μ_{s+1} – μ_s
            ab[3, 0:-3:2] = qi  # μ_{s+1} – dλ_s
            ab[3, 1::2] = 0.0
            _, sol, info = _dpbsv(ab, rhs, lower=1, overwrite_ab=1)
            if info == 0 or clamp:
                break
        if info != 0:
            break
        dl = sol[0::2]
        f = nv * (dl + 1j * sol[1::2])
        f2 = g.copy()
        f2[1:] += f
        f2[:-1] -= f
        dz = -w * f2
        step = 1.0
        for _ in range(4):
            zc, lc = z + step * dz, lam + step * dl
            trial = residual(zc, lc)
            if trial[4] < size:  # (NaN compares false: a non-finite trial is halved too)
                break
            step *= 0.5
        else:
            # no step of 1/8 or more reduces the residual: stop at the best iterate so far (taking
            # the last trial anyway once stretched a 200-point chain swinging into a block at
            # 30 Hz x 2 substeps to 2.9 times its length in one frame)
            return z, np.ones(n, dtype=bool), passes + iterations
        z, lam[:] = zc, lc
        length, nv, g, rc, size = trial
    return z, np.ones(n, dtype=bool), passes + iterations


def damp(v: np.ndarray, z: np.ndarray, w: np.ndarray, b_h: np.ndarray) -> np.ndarray:
    """Implicit axial damping of the segments' stretch rate (complex velocities ``v``).

    ``b_h`` (n,) is h · b per segment (b in N·s/m). Solves
    (J·W·Jᵀ + (h·B)⁻¹) μ = J·v exactly, so any damping is stable; b → ∞
    removes the stretch rate entirely. Returns new velocities.
    """
    d = z[1:] - z[:-1]
    n = d / np.maximum(np.abs(d), 1e-12)
    u = ((v[1:] - v[:-1]) * n.conj()).real  # stretch rate of each segment, m/s
    wa, wb = w[:-1], w[1:]
    diag = wa + wb + 1.0 / b_h
    off = -w[1:-1] * (n[:-1] * n[1:].conj()).real
    _, _, mu, info = _dptsv(diag, off, u)
    if info != 0:
        mu = u / diag
    imp = n * mu
    v = v.copy()
    v[:-1] += wa * imp
    v[1:] -= wb * imp
    return v


def explicit_forces(z: np.ndarray, v: np.ndarray, rest: np.ndarray, k: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The prototype's spring law (two-sided Hooke springs plus relative-velocity damping).

    F_i = Σ_neighbours k (|d| − L)/|d| · d + b (v_j − v_i), d = r_j − r_i.
    Kept as the reference method: explicit in stiffness, so it is stable only
    while the step resolves the stiffest spring's period. Complex in and out.
    """
    d = z[1:] - z[:-1]
    length = np.maximum(np.abs(d), 1e-12)
    fs = k * (length - rest) / length * d + b * (v[1:] - v[:-1])
    f = np.zeros_like(z)
    f[:-1] += fs
    f[1:] -= fs
    return f


def restore_swing(z: np.ndarray, z_start: np.ndarray, v_free: np.ndarray, m: np.ndarray, h: float) -> np.ndarray:
    """Turn the projected chain about its fixed anchor ``z[0]`` to keep the swing's angular momentum.

    The length constraints and the anchor's reaction exert no torque about the anchor, so over a
    substep the chain's angular momentum about it changes only by what pymunk applied (gravity,
    contacts, the avatar's control), which is in the velocities ``v_free`` it left. With the
    substep's start positions ``z_start`` as lever arms that is SHAKE's discrete angular momentum,
    which the constrained Verlet step conserves exactly: Σ m (z_start − a) × (z − z_start)/h must
    equal Σ m (z_start − a) × v_free. The closest-point projection misses it by a little every
    substep (the chord of the swing is shorter than its arc), which over a minute of swinging
    took 44 % of a 6 m pendulum's energy at 240 Hz. A rigid rotation about the anchor keeps every
    segment's length, so it restores the swing without undoing the projection. ``m`` (n+1,) masses,
    0 where fixed; node 0 is the anchor. Returns the turned positions.
    """
    a = z[0]
    r0 = (z_start - a).conj() * m
    # cross(p, q) = Im(conj(p)·q). Turned by φ the momentum is Im(A·e^{iφ})/h with A = Σ r0·(z − a)
    # (the r0·(z_start − a) terms are real), so the angle that gives the wanted W is exact:
    # |A|·sin(arg A + φ) = h·W.
    want = float((r0 * v_free).imag.sum())
    A = complex((r0 * (z - a)).sum())
    s = h * want / abs(A) if abs(A) > 0.0 else math.inf
    if not abs(s) <= 1.0:
        return z
    alpha = math.atan2(A.imag, A.real)
    base = math.asin(s)
    # of the two solutions α + φ = asin(s) or π − asin(s), the smaller turn
    phi = min(((base - alpha + math.pi) % (2 * math.pi) - math.pi,
               (math.pi - base - alpha + math.pi) % (2 * math.pi) - math.pi), key=abs)
    if abs(phi) > 0.1:  # not a small correction: something else (a contact) moved the chain
        return z
    turned = a + (z - a) * complex(math.cos(phi), math.sin(phi))
    turned[0] = a
    return turned
