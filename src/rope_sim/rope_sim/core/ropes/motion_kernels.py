"""Velocity-level chain kernels: implicit axial damping, the prototype's explicit spring forces,
and the swing restoration (see the chain_solver functions of the same names for the reasons).

Positions and velocities are interleaved (x, y) float64 arrays, as in chain_kernels.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from .chain_kernels import directions, move_nodes
from .linalg_kernels import copy_into, spd_tridiag_solve


@kernel
def damp(v_in, z, w, b_h):
    """Solve (J·W·Jᵀ + (h·B)⁻¹) μ = J·v and return the damped velocities."""
    v = v_in.copy()
    damp_into(v, z, w, b_h)
    return v


@kernel
def damp_into(v, z, w, b_h):
    """``damp``, on ``v`` in place."""
    n = b_h.shape[0]
    length, nx, ny = np.empty(n), np.empty(n), np.empty(n)
    u, diag, dd, off, mu = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    directions(z, length, nx, ny)
    for s in range(n):
        u[s] = (v[2 * s + 2] - v[2 * s]) * nx[s] + (v[2 * s + 3] - v[2 * s + 1]) * ny[s]
        diag[s] = w[s] + w[s + 1] + 1.0 / b_h[s]
        if s < n - 1:
            off[s] = -w[s + 1] * (nx[s] * nx[s + 1] + ny[s] * ny[s + 1])
    copy_into(dd, diag)
    if n == 1:
        mu[0] = u[0] / diag[0]
    elif spd_tridiag_solve(dd, off, u, mu) != 0:
        for s in range(n):
            mu[s] = u[s] / diag[s]
    move_nodes(v, w, nx, ny, mu)


@kernel
def projected_velocities(v, z, z_pred, w, h, b_h, with_damping):
    """Velocities after a projection: v + (z − z_pred)/h (position-based dynamics), then the axial
    damping when ``with_damping`` (``b_h`` = h·b per segment). Returns new velocities."""
    out = np.empty_like(v)
    for i in range(v.shape[0]):
        out[i] = v[i] + (z[i] - z_pred[i]) / h
    if with_damping:
        damp_into(out, z, w, b_h)
    return out


@kernel
def explicit_forces(z, v, rest, k, b):
    """F_i = Σ_neighbours k (|d| − L)/|d| · d + b (v_j − v_i), d = r_j − r_i."""
    n = rest.shape[0]
    f = np.zeros(2 * (n + 1))
    for s in range(n):
        dx = z[2 * s + 2] - z[2 * s]
        dy = z[2 * s + 3] - z[2 * s + 1]
        length = max(math.sqrt(dx * dx + dy * dy), 1e-12)
        c = k[s] * (length - rest[s]) / length
        fx = c * dx + b[s] * (v[2 * s + 2] - v[2 * s])
        fy = c * dy + b[s] * (v[2 * s + 3] - v[2 * s + 1])
        f[2 * s] += fx
        f[2 * s + 1] += fy
        f[2 * s + 2] -= fx
        f[2 * s + 3] -= fy
    return f


@kernel
def restore_swing(z, z_start, v_free, m, h):
    """The turn about node 0 that gives SHAKE's discrete angular momentum, in the frame of node 0
    (a kinematic anchor moves at its velocity ``v_free[0]``; a static one is at rest, and the
    frame is the level's). Returns (turned positions, whether it turned): not when no turn of
    at most 0.1 rad does it."""
    ax, ay = z[0], z[1]  # the anchor now: the turn is about it
    sx, sy = z_start[0], z_start[1]  # where it was at the substep's start
    ux, uy = v_free[0], v_free[1]  # its velocity over the substep
    want, a_re, a_im = 0.0, 0.0, 0.0
    for i in range(m.shape[0]):
        px = (z_start[2 * i] - sx) * m[i]  # r0 = conj(z_start − a)·m = (px, −py)
        py = (z_start[2 * i + 1] - sy) * m[i]
        want += px * (v_free[2 * i + 1] - uy) - py * (v_free[2 * i] - ux)
        qx, qy = z[2 * i] - ax, z[2 * i + 1] - ay
        a_re += px * qx + py * qy
        a_im += px * qy - py * qx
    size = math.sqrt(a_re * a_re + a_im * a_im)
    s = h * want / size if size > 0.0 else math.inf
    if not abs(s) <= 1.0:
        return z, False
    alpha = math.atan2(a_im, a_re)
    base = math.asin(s)
    # of the two solutions α + φ = asin(s) or π − asin(s), the smaller turn
    p1 = (base - alpha + math.pi) % (2 * math.pi) - math.pi
    p2 = (math.pi - base - alpha + math.pi) % (2 * math.pi) - math.pi
    phi = p2 if abs(p2) < abs(p1) else p1
    if abs(phi) > 0.1:  # not a small correction: something else (a contact) moved the chain
        return z, False
    c, sn = math.cos(phi), math.sin(phi)
    out = np.empty_like(z)
    out[0], out[1] = ax, ay
    for i in range(1, m.shape[0]):
        qx, qy = z[2 * i] - ax, z[2 * i + 1] - ay
        out[2 * i] = ax + (qx * c - qy * sn)
        out[2 * i + 1] = ay + (qx * sn + qy * c)
    return out, True


@kernel
def states_close(x, v, x_ref, v_ref, tol_x, tol_v):
    """Whether every position is within ``tol_x`` and every velocity within ``tol_v`` of the
    reference, per coordinate (NaN is never close)."""
    for i in range(x.shape[0]):
        if not (abs(x[i] - x_ref[i]) <= tol_x and abs(v[i] - v_ref[i]) <= tol_v):
            return False
    return True


@kernel
def state_summary(x, v):
    """One pass over a chain's positions and velocities: (all finite, min x, max x, min y, max y,
    length along the points, largest speed)."""
    finite = True
    lo_x, hi_x, lo_y, hi_y = np.inf, -np.inf, np.inf, -np.inf
    length, vmax = 0.0, 0.0
    for i in range(x.shape[0] // 2):
        px, py, vx, vy = x[2 * i], x[2 * i + 1], v[2 * i], v[2 * i + 1]
        finite = finite and np.isfinite(px) and np.isfinite(py) and np.isfinite(vx) and np.isfinite(vy)
        lo_x, hi_x, lo_y, hi_y = min(lo_x, px), max(hi_x, px), min(lo_y, py), max(hi_y, py)
        vmax = max(vmax, math.sqrt(vx * vx + vy * vy))
        if i > 0:
            dx, dy = px - x[2 * i - 2], py - x[2 * i - 1]
            length += math.sqrt(dx * dx + dy * dy)
    return finite, lo_x, hi_x, lo_y, hi_y, length, vmax


@kernel
def movable_bounds(z, movable):
    """(count, min x, max x, min y, max y) of the movable points of interleaved positions ``z``."""
    count = 0
    lo_x, hi_x, lo_y, hi_y = np.inf, -np.inf, np.inf, -np.inf
    for i in range(movable.shape[0]):
        if movable[i]:
            count += 1
            px, py = z[2 * i], z[2 * i + 1]
            lo_x, hi_x, lo_y, hi_y = min(lo_x, px), max(hi_x, px), min(lo_y, py), max(hi_y, py)
    return count, lo_x, hi_x, lo_y, hi_y
