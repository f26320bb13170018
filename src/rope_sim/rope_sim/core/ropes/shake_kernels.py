"""One-sided (and single-segment) projections as compiled loops: the closest point by
Gauss-Newton, and SHAKE along the substep's start directions (see chain_solver.project).

Positions are interleaved (x, y) float64 arrays, as in chain_kernels; ``active`` (bool, one per
segment) is written in place, and so are the multipliers ``lam``.
"""
from __future__ import annotations

import numpy as np

from ..jit import kernel
from .chain_kernels import add_multipliers, directions, move_nodes
from .linalg_kernels import copy_into, max_abs, spd_tridiag_solve, tridiag_solve


@kernel
def residuals(length, rest, alpha_t, lam, unilateral, active, r):
    """r = length − rest − α̃λ; one-sided: a segment is active while stretched or in tension and
    an inactive one's residual is 0. Returns whether any segment is active."""
    any_active = False
    for s in range(rest.shape[0]):
        r[s] = max(length[s], 1e-12) - rest[s] - alpha_t[s] * lam[s]
        if unilateral:
            active[s] = r[s] > 0.0 or lam[s] > 0.0
            if not active[s]:
                r[s] = 0.0
        else:
            active[s] = True
        any_active = any_active or active[s]
    return any_active


@kernel
def closest(z_in, w, rest, alpha_t, lam, iterations, tol, unilateral, active):
    """chain_solver.project_closest's general path (one-sided segments, or one segment).
    Returns (positions, passes)."""
    n = rest.shape[0]
    z = z_in.copy()
    length, nx, ny = np.empty(n), np.empty(n), np.empty(n)
    r, diag, dd, off, dlam = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for passes in range(iterations):
        directions(z, length, nx, ny)
        if not residuals(length, rest, alpha_t, lam, unilateral, active, r):
            return z, passes
        for s in range(n):
            diag[s] = w[s] + w[s + 1] + alpha_t[s] if active[s] else 1.0
            if s < n - 1:
                both = active[s] and active[s + 1]
                off[s] = -w[s + 1] * (nx[s] * nx[s + 1] + ny[s] * ny[s + 1]) if both else 0.0
        if max_abs(r, 0, n, 1) < tol:
            return z, passes
        copy_into(dd, diag)
        if n == 1:
            dlam[0] = r[0] / diag[0]
        elif spd_tridiag_solve(dd, off, r, dlam) != 0:  # not positive definite: be safe
            for s in range(n):
                dlam[s] = r[s] / diag[s]
        add_multipliers(lam, dlam, unilateral)
        move_nodes(z, w, nx, ny, dlam)
    return z, iterations


@kernel
def shake(z_in, z_start, w, rest, alpha_t, lam, iterations, tol, unilateral, min_cos, stall, active):
    """chain_solver._project_shake: Newton on the multipliers, corrections along the start
    directions. Returns (positions, passes, status): 1 converged, 0 stopped unconverged (stalled
    or out of passes), −1 broke down (the caller starts over with the closest point)."""
    n = rest.shape[0]
    z = z_in.copy()
    l0, n0x, n0y = np.empty(n), np.empty(n), np.empty(n)
    directions(z_start, l0, n0x, n0y)
    length, nx, ny = np.empty(n), np.empty(n), np.empty(n)
    r, diag, sub, sup, dlam = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    last = np.inf
    for passes in range(iterations + 1):
        directions(z, length, nx, ny)
        if not residuals(length, rest, alpha_t, lam, unilateral, active, r):
            return z, passes, 1
        worst = max_abs(r, 0, n, 1)
        if worst < tol:
            return z, passes, 1
        if passes == iterations or worst > stall * last:
            return z, passes, 0
        last = worst
        for s in range(n):
            c = nx[s] * n0x[s] + ny[s] * n0y[s]
            if c < min_cos:
                return z, passes, -1
            diag[s] = (w[s] + w[s + 1]) * c + alpha_t[s]
        if n == 1:
            if diag[0] <= 0.0:
                return z, passes, -1
            dlam[0] = r[0] / diag[0]
        else:
            for s in range(n):
                if unilateral and not active[s]:
                    diag[s] = 1.0
                dlam[s] = r[s]
            for s in range(n - 1):
                both = active[s] and active[s + 1]
                sub[s] = -w[s + 1] * (nx[s + 1] * n0x[s] + ny[s + 1] * n0y[s]) if both else 0.0
                sup[s] = -w[s + 1] * (nx[s] * n0x[s + 1] + ny[s] * n0y[s + 1]) if both else 0.0
            if tridiag_solve(sub, diag, sup, dlam) != 0:
                return z, passes, -1
            for s in range(n):
                if not np.isfinite(dlam[s]):
                    return z, passes, -1
        add_multipliers(lam, dlam, unilateral)
        move_nodes(z, w, n0x, n0y, dlam)
    return z, iterations, 0


@kernel
def project(z, z_start, w, rest, alpha_t, lam, iterations, tol, unilateral, min_cos, shake_passes, stall,
            active):
    """chain_solver.project with start positions: SHAKE while it converges, then the closest point
    from its iterate; the closest point from ``z`` with the whole budget if SHAKE broke down.
    Returns (positions, passes)."""
    lam0 = lam.copy()
    zs, passes, status = shake(z, z_start, w, rest, alpha_t, lam, min(iterations, shake_passes), tol,
                               unilateral, min_cos, stall, active)
    if status < 0:
        copy_into(lam, lam0)
        return closest(z, w, rest, alpha_t, lam, iterations, tol, unilateral, active)
    if status == 1 or passes >= iterations:
        return zs, passes
    # the closest point from SHAKE's iterate, SHAKE's compliance stretch taken into the rest lengths
    lam_c = np.zeros_like(lam)
    zc, more = closest(zs, w, rest + alpha_t * lam, alpha_t, lam_c, iterations - passes, tol, unilateral, active)
    for s in range(lam.shape[0]):
        lam[s] += lam_c[s]
    return zc, passes + more
