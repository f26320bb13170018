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
Repeating the projection with the gradients at the current iterate (Newton)
treats the transverse ("geometric stiffness") direction implicitly as well,
which keeps long taut chains stable where a single linearisation is not.

Chains use two-sided segments: a segment keeps its length both ways, but the
joints are free hinges, so the chain as a whole folds instead of pushing (as a
real chain does). Keeping every segment in the system keeps the Newton
iteration convergent: with one-sided segments the active set flips between
passes and a 24-point chain under a 100:1 end mass stretched by 20 % at 8
substeps x 2 passes, against 1e-6 two-sided (measured). The single-segment
straight rope is one-sided: a slack straight rope must not push.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

_dptsv_lapack = lapack.dptsv


def _dptsv(d: np.ndarray, e: np.ndarray, b: np.ndarray):
    """LAPACK's SPD tridiagonal solve; one segment (which LAPACK's wrapper refuses) in closed form."""
    if d.shape[0] == 1:
        return d, e, b / d, 0
    return _dptsv_lapack(d, e, b)


def project(z: np.ndarray, w: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray,
            lam: np.ndarray, iterations: int, tol: float,
            unilateral: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
    """Project node positions ``z`` onto the chain's length constraints.

    Positions are complex numbers x + iy (n+1,): half the numpy calls of an
    (n, 2) array, which is what costs at these sizes. ``w`` (n+1,) inverse
    masses (0 = fixed), ``rest`` (n,) segment rest lengths, ``alpha_t`` (n,)
    compliance / h² per segment (0 = inextensible), ``lam`` (n,) accumulated
    multipliers of this substep (tension·h², updated in place). Stops after
    ``iterations`` Newton passes or once every segment's residual is below
    ``tol`` (metres). ``unilateral`` segments act only while stretched or
    carrying tension. Returns (z, active mask, passes used).
    """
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
        if np.abs(r).max() < tol:
            return z, active, passes
        info, dlam = 0, None
        _, _, dlam, info = _dptsv(diag, off, r)
        if info != 0:  # not positive definite: cannot happen with w > 0 somewhere; be safe
            dlam = r / diag
        if unilateral:
            new = np.maximum(lam + dlam, 0.0)
            dlam = new - lam
            lam[:] = new
        else:
            lam += dlam
        imp = n * dlam
        z[:-1] += wa * imp
        z[1:] -= wb * imp
    return z, active, iterations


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
