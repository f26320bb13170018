"""The chain projection's passes as compiled loops (see chain_solver for the method and reasons).

Positions are float64 arrays of interleaved (x, y) pairs: a complex array viewed as floats
(``z.view(np.float64)``), so the callers' complex arrays cross without a copy. Each function is
one whole projection, all its passes in one call. chain_solver holds the public functions and
the constants.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from .linalg_kernels import array_max, band_ldl_solve, copy_into, max_abs, spd_tridiag_solve

_NO_BEND = 1e250  # 1/(geometric stiffness) of a segment without tension: no transverse coupling


@kernel
def directions(z, length, nx, ny):
    """Segment lengths and unit directions of positions ``z``. (sqrt(dx² + dy²), not math.hypot:
    Python's hypot and the C library's differ in the last bit, the compiled and Python runs would too.)"""
    for s in range(length.shape[0]):
        dx = z[2 * s + 2] - z[2 * s]
        dy = z[2 * s + 3] - z[2 * s + 1]
        ln = math.sqrt(dx * dx + dy * dy)
        length[s] = ln
        inv = 1.0 / max(ln, 1e-12)
        nx[s] = dx * inv
        ny[s] = dy * inv


@kernel
def move_nodes(z, w, nx, ny, dlam):
    """Node k by +w_k·n_k·Δλ_k, node k+1 by −w_{k+1}·n_k·Δλ_k (node k: the first, then the second)."""
    n = dlam.shape[0]
    for k in range(n + 1):
        if k < n:
            z[2 * k] += w[k] * (nx[k] * dlam[k])
            z[2 * k + 1] += w[k] * (ny[k] * dlam[k])
        if k > 0:
            z[2 * k] -= w[k] * (nx[k - 1] * dlam[k - 1])
            z[2 * k + 1] -= w[k] * (ny[k - 1] * dlam[k - 1])


@kernel
def add_multipliers(lam, dlam, unilateral):
    """λ += Δλ, kept ≥ 0 when unilateral (Δλ becomes the step actually taken)."""
    for s in range(lam.shape[0]):
        if unilateral:
            new = max(lam[s] + dlam[s], 0.0)
            dlam[s] = new - lam[s]
            lam[s] = new
        else:
            lam[s] += dlam[s]


@kernel
def length_residual(z, target, length, nx, ny, r):
    """Lengths and directions of ``z`` (``directions``), the residual r = length − target per
    segment, and Σ r²."""
    directions(z, length, nx, ny)
    ss = 0.0
    for s in range(r.shape[0]):
        r[s] = length[s] - target[s]
        ss += r[s] * r[s]
    return ss


@kernel
def gauss_newton(z_pred, w, rest, alpha_t, lam, iterations, tol, exact, gn_passes, reaim_max):
    """A two-sided chain's closest-point projection (chain_solver._gauss_newton). Returns
    (positions, passes)."""
    n = rest.shape[0]
    z = z_pred.copy()
    if exact != 0.0:
        return z, kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations, tol, 0, exact)
    diag, target = np.empty(n), np.empty(n)  # (loops, not array expressions: each of those compiles for itself)
    compliant = False
    for s in range(n):
        diag[s] = w[s] + w[s + 1] + alpha_t[s]
        compliant = compliant or alpha_t[s] != 0.0
    for s in range(n):
        target[s] = rest[s] + alpha_t[s] * lam[s] if compliant else rest[s]
    reaims = 1
    switch = min(gn_passes, max(2, iterations // 2))
    tol2 = tol * tol
    length, nx, ny = np.empty(n), np.empty(n), np.empty(n)
    r, dd, off, dlam = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for passes in range(iterations):
        ss = length_residual(z, target, length, nx, ny, r)
        if ss < tol2:
            if reaims == 0 or passes > reaim_max:
                return z, passes
            # re-aim: the whole multiplier from the prediction along the final directions
            reaims -= 1
            copy_into(z, z_pred)
            move_nodes(z, w, nx, ny, lam)
            ss = length_residual(z, target, length, nx, ny, r)
            if ss < tol2:
                return z, passes
        if passes == switch:
            return z, kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations - passes, tol, passes, 0.0)
        for s in range(n - 1):
            off[s] = (nx[s] * nx[s + 1] + ny[s] * ny[s + 1]) * -w[s + 1]
        copy_into(dd, diag)
        if spd_tridiag_solve(dd, off, r, dlam) != 0:  # not positive definite: be safe
            for s in range(n):
                dlam[s] = r[s] / diag[s]
        for s in range(n):
            lam[s] += dlam[s]
            if compliant:
                target[s] = target[s] + alpha_t[s] * dlam[s]
        move_nodes(z, w, nx, ny, dlam)
    return z, iterations


@kernel
def kkt_residual(z, z_pred, lam, w, rest, alpha_t, length, nx, ny, g, r):
    """Lengths (at least 1e-12), directions, the stationarity residual g = M(z − z*) − Jᵀλ (0 at
    fixed nodes) and the length residual r of an iterate; returns max|r| + max|g| (NaN-aware)."""
    n = rest.shape[0]
    directions(z, length, nx, ny)
    for s in range(n):
        length[s] = max(length[s], 1e-12)
        r[s] = length[s] - rest[s] - alpha_t[s] * lam[s]
    for k in range(n + 1):
        if w[k] == 0.0:
            g[2 * k] = 0.0
            g[2 * k + 1] = 0.0
            continue
        m = 1.0 / w[k]
        gx = m * (z[2 * k] - z_pred[2 * k])
        gy = m * (z[2 * k + 1] - z_pred[2 * k + 1])
        if k < n:
            gx -= nx[k] * lam[k]
            gy -= ny[k] * lam[k]
        if k > 0:
            gx += nx[k - 1] * lam[k - 1]
            gy += ny[k - 1] * lam[k - 1]
        g[2 * k] = gx
        g[2 * k + 1] = gy
    return max_abs(r, 0, n, 1) + max_hypot(g)


@kernel
def max_hypot(g):
    """max |(g[2i], g[2i+1])|, NaN if any is NaN (as numpy's max of complex abs)."""
    m = 0.0
    for i in range(g.shape[0] // 2):
        a = math.sqrt(g[2 * i] * g[2 * i] + g[2 * i + 1] * g[2 * i + 1])
        if a != a:
            return a
        if a > m:
            m = a
    return m


@kernel
def kkt_matrix(ab, w, alpha_t, lam, length, nx, ny, clamp):
    """The segment-space Newton matrix (chain_solver._kkt_newton) in lower band storage."""
    n = lam.shape[0]
    ab[:, :] = 0.0
    for s in range(n):
        wsum = w[s] + w[s + 1]
        geo = lam[s] / length[s]
        if clamp:
            geo = max(geo, 0.0)
        ab[0, 2 * s] = wsum + alpha_t[s]
        ab[0, 2 * s + 1] = wsum + 1.0 / (1.0 / _NO_BEND if abs(geo) < 1.0 / _NO_BEND else geo)
        if s < n - 1:
            qr = (nx[s] * nx[s + 1] + ny[s] * ny[s + 1]) * -w[s + 1]
            qi = (ny[s] * nx[s + 1] - nx[s] * ny[s + 1]) * -w[s + 1]
            ab[1, 2 * s + 1] = -qi  # dλ_{s+1} – μ_s
            ab[2, 2 * s] = qr  # dλ_{s+1} – dλ_s
            ab[2, 2 * s + 1] = qr  # μ_{s+1} – μ_s
            ab[3, 2 * s] = qi  # μ_{s+1} – dλ_s


@kernel
def kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations, tol, passes, stationary):
    """Full Newton on the KKT system, ``z`` and ``lam`` updated in place (chain_solver._kkt_newton).
    Returns the pass count (``passes`` plus this call's)."""
    n = rest.shape[0]
    m2 = 2 * (n + 1)
    length, nx, ny, r, g = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(m2)
    tl, tnx, tny, tr, tg = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(m2)
    zc, lc = np.empty(m2), np.empty(n)
    ab, rhs, sol, dz = np.empty((4, 2 * n)), np.empty(2 * n), np.empty(2 * n), np.empty(m2)
    size = kkt_residual(z, z_pred, lam, w, rest, alpha_t, length, nx, ny, g, r)
    wmax = array_max(w)
    for k in range(iterations):
        if max_abs(r, 0, n, 1) < tol:
            if stationary == 0.0:
                return passes + k
            if max_hypot(g) * wmax < stationary:
                return passes + k
        for s in range(n):  # (J·W·g, T·W·g) per segment
            ux = w[s + 1] * g[2 * s + 2] - w[s] * g[2 * s]
            uy = w[s + 1] * g[2 * s + 3] - w[s] * g[2 * s + 1]
            rhs[2 * s] = r[s] - (nx[s] * ux + ny[s] * uy)
            rhs[2 * s + 1] = -(nx[s] * uy - ny[s] * ux)
        info = 0
        for clamp in (False, True):
            kkt_matrix(ab, w, alpha_t, lam, length, nx, ny, clamp)
            copy_into(sol, rhs)
            info = band_ldl_solve(ab, sol)
            if info == 0:
                break
        if info != 0:
            break
        for i in range(n + 1):  # dz = −W (g + Jᵀ(dλ, μ))
            fx, fy = g[2 * i], g[2 * i + 1]
            if i > 0:
                dl, mu = sol[2 * i - 2], sol[2 * i - 1]
                fx += nx[i - 1] * dl - ny[i - 1] * mu
                fy += ny[i - 1] * dl + nx[i - 1] * mu
            if i < n:
                dl, mu = sol[2 * i], sol[2 * i + 1]
                fx -= nx[i] * dl - ny[i] * mu
                fy -= ny[i] * dl + nx[i] * mu
            dz[2 * i] = -w[i] * fx
            dz[2 * i + 1] = -w[i] * fy
        step = 1.0
        accepted = False
        for _ in range(4):
            for i in range(m2):
                zc[i] = z[i] + step * dz[i]
            for s in range(n):
                lc[s] = lam[s] + step * sol[2 * s]
            trial = kkt_residual(zc, z_pred, lc, w, rest, alpha_t, tl, tnx, tny, tg, tr)
            if trial < size:  # (NaN compares false: a non-finite trial is halved too)
                accepted = True
                break
            step *= 0.5
        if not accepted:  # stop at the best iterate so far (chain_solver._kkt_newton)
            return passes + iterations
        copy_into(z, zc)
        copy_into(lam, lc)
        length, tl = tl, length
        nx, tnx = tnx, nx
        ny, tny = tny, ny
        g, tg = tg, g
        r, tr = tr, r
        size = trial
    return passes + iterations
