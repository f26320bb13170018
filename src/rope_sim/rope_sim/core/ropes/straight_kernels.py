"""The straight rope's usual substep in one compiled call: no wrap, no unwrap, in the air.

Almost every substep of a straight rope sweeps past no corner, keeps its pivots and integrates
(or projects) the moving segment from a static point. ``common_substep`` runs that case
(StraightRope.post_substep's sweep, unwrap test and free flight or projection) as one kernel, so
the substep pays one call instead of a few dozen Python operations. It decides only what it
decides exactly as the Python path does: the same tests in the same IEEE arithmetic, the lengths
that Python's ``math.hypot`` gives passed in (numba's hypot may differ from it in the last bit),
the same sub-kernels (``wrap.first_by_angle``, ``elastic_kernels.integrate_pinned``,
``projection.project_pinned``). Whenever the Python path
would do more than that (a corner hit, an unwrap, a sweep whose box leaves the corner finder's
kept box) it returns ``ok`` False, having changed nothing, and the rope runs the Python path.
"""
from __future__ import annotations

import numpy as np

from ..jit import kernel
from .elastic_kernels import NO_EVENT, in_free_fall, integrate_pinned, micro_steps, multiplier
from .projection import project_pinned
from .wrap import _SIN_TOL, UNWRAP_SIN, first_by_angle, triangle_box


# the items of common_substep's ``fixed`` argument (what changes only with the pivots, the
# parameters and the corner finder's kept box: one array is cheaper to pass than its items)
FIXED_ITEMS = ("qx", "qy", "px", "py", "nu", "sign", "exclude", "has_pivot", "has_index", "stiffness",
               "damping", "iterations", "shake_passes", "shake_stall", "near_x0", "near_y0", "near_x1", "near_y1")


@kernel
def common_substep(ax: float, ay: float, a0x: float, a0y: float, n0: float, n1: float, v1: complex, w1: float,
                   rest: float, span: float, h: float, fixed: np.ndarray, kept: np.ndarray, points: np.ndarray,
                   scratch: np.ndarray, v0: complex, integrate: bool, g: complex,
                   no_event: np.ndarray) -> tuple[bool, bool, int, complex, complex, int, float]:
    """One usual substep of the moving segment from the static point q to the avatar predicted at a.

    a0: the avatar a substep ago; n0, n1: |a0 - q|, |a - q| by math.hypot; ``rest`` the moving
    segment's rest length, ``span`` the whole rope's (its stretch spreads over it); ``fixed`` holds the
    FIXED_ITEMS (flags and counts as floats). The sweep (q, a0, a) is CornerFinder.first's:
    ``near_*`` the finder's kept box, ``kept`` its corners (rows of ``points``) in the index's
    order, ``scratch`` room for them. The unwrap test is wrap.unwound_length's for the last pivot
    at q after the point p (``nu`` = |q - p|, winding ``sign``). Then, as
    StraightRope does: with ``integrate`` (the avatar's velocity ``v0`` at the start of the
    substep is known, nothing asks for a projection), where pymunk's substep was free fall under
    gravity ``g`` (elastic_kernels.in_free_fall) and elastic_kernels.micro_steps allows, the substep
    integrated from
    its start (a - h·v1, v0) under pymunk's acceleration (v1 - v0) / h (StraightRope._fly with
    no event; ``no_event`` is elastic_kernels.NO_EVENT); else projection.project_pinned from a0
    (SHAKE) and the velocity ``v1`` updated and damped (StraightRope._project_static).
    Returns (ok, swept: the sweep counts as one, candidates handed to the wrap test, avatar
    position, velocity, passes or micro-steps, multiplier).
    """
    qx, qy, px, py, nu, sign = fixed[0], fixed[1], fixed[2], fixed[3], fixed[4], fixed[5]
    exclude, has_pivot, has_index = int(fixed[6]), fixed[7] != 0.0, fixed[8] != 0.0
    stiffness, damping, iterations = fixed[9], fixed[10], int(fixed[11])
    shake_passes, shake_stall = int(fixed[12]), fixed[13]
    d0x, d0y, d1x, d1y = a0x - qx, a0y - qy, ax - qx, ay - qy
    area = d0x * d1y - d0y * d1x
    swept = not (n0 < 1e-12 or n1 < 1e-12 or abs(area) <= _SIN_TOL * n0 * n1)
    count = 0
    if swept and has_index:
        x0, y0, x1, y1 = triangle_box(qx, qy, a0x, a0y, ax, ay)
        if not (fixed[14] <= x0 and fixed[15] <= y0 and x1 <= fixed[16] and y1 <= fixed[17]):
            return False, swept, 0, 0j, 0j, 0, 0.0  # the finder asks its index again
        for m in range(kept.shape[0]):
            k = kept[m]
            cx, cy = points[k, 0], points[k, 1]
            if cx >= x0 and cx <= x1 and cy >= y0 and cy <= y1:
                scratch[count] = k
                count += 1
        if count > 0:
            s = 1.0 if area > 0 else -1.0
            if first_by_angle(qx, qy, a0x, a0y, ax, ay, s, n0, n1, points, scratch[:count], exclude) != -1:
                return False, swept, count, 0j, 0j, 0, 0.0  # a wrap (or a corner on the line)
    if has_pivot and not (nu < 1e-12 or n1 < 1e-9):
        ux, uy = qx - px, qy - py
        if not (sign * (ux * d1y - uy * d1x) >= -UNWRAP_SIN * nu * n1):
            return False, swept, count, 0j, 0j, 0, 0.0  # it unwraps
    q, a = complex(qx, qy), complex(ax, ay)
    if integrate and in_free_fall(a, v1, v0, h, complex(a0x, a0y), g):
        n = micro_steps(w1, span, stiffness, damping, h)
        if n > 0:
            an, v, _, _ = integrate_pinned(q, a - h * v1, v0, (v1 - v0) / h, w1, rest, span, stiffness, damping,
                                           h / n, n, no_event)
            return True, swept, count, an, v, n, multiplier(q, an, rest, span, stiffness, h)
    alpha_t = span / stiffness / (h * h)
    an, active, passes, lam = project_pinned(q, a, complex(a0x, a0y), w1, rest, alpha_t, 0.0, iterations,
                                             1e-7 * rest, shake_passes, shake_stall)
    v1 += (an - a) / h
    if damping > 0.0 and active:  # a slack rope neither pushes nor damps
        d = an - q
        n = d / max(abs(d), 1e-12)
        b_h = h * damping / span
        mu = (v1 * n.conjugate()).real / (w1 + 1.0 / b_h)
        v1 -= w1 * n * mu
    return True, swept, count, an, v1, passes, lam


def warm_up() -> None:
    """Compile, or load from numba's cache, the kernel with the argument types of the rope's calls
    (and the swept box, which CornerFinder.first calls from Python too)."""
    triangle_box(0.0, 0.0, 0.5, -0.5, 0.6, -0.5)
    pts = np.array(((0.6, -0.2), (5.0, 5.0)))
    fixed = np.array((0.0, 0.0, -1.0, 0.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1e8, 10.0, 10.0, 4.0, 0.5, -1.0, -1.0, 1.0, 1.0))
    for integrate in (True, False):
        common_substep(0.6, -0.5, 0.5, -0.5, 0.7, 0.78, 0.1 + 0.2j, 0.2, 0.7, 0.7, 1e-3, fixed,
                       np.array((0, 1), dtype=np.int64), pts, np.zeros(2, dtype=np.int64), 0.1 + 0.19j, integrate,
                       -9.81j, NO_EVENT)
