"""The straight rope's elastic segment in free flight, integrated rather than projected.

In the air, from a static point, the straight rope and its avatar are an elastic pendulum: a point
mass on a one-sided spring (k = EA / span, axial damping c = rope.damping / span) under gravity,
where the span is the whole rope's rest length: the rope slides freely round its pivots, so it
stretches evenly along all of it (StraightRope._span; without pivots the span is the moving
segment's own rest length). A
compliant projection (XPBD) steps that system like implicit Euler: it damps the rope's axial
vibration and, with it, part of the swing (about 1 % of the swing's energy a minute at 60 Hz), and
its swing has the O(h²) period error of any second-order step. ``integrate_pinned`` follows the
motion instead: classical Runge–Kutta in micro-steps short enough for the axial vibration
(ω·d ≤ MICRO_OMEGA_H, ω the larger of sqrt(k/m) and c/m), from the avatar's state at the start of
the substep, wherever pymunk's substep was free fall (``in_free_fall``). The swing's error then
sits far below the substep's.

A slack rope that snaps taut is caught inelastically, as a game's rope is, instead of bouncing
the body back off an undamped stiff spring: the micro-step that takes it taut ends on the rest
length with the outward speed gone. So is a rope that starts a micro-step on its rest length
moving outwards (one just fired at a body flying away); one released there at rest swings. A
wrap or an unwrap is an event of the integration (``integrate_pinned``'s ``event``): the substep
stops at the first micro-step past it, and the rope goes on round its new pivot from there, so
the rope's state is continuous across it.

Where the vibration is too fast to follow at a bearable cost (more than MAX_MICRO micro-steps a
substep: a short or very stiff segment), ``micro_steps`` says 0 and the rope projects, as it does
every substep that is not free fall (on the ground, against a wall, while reeling, with moving
fixed points, right after a live stiffness change).
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel

# RK4's phase error is about (ω·d)^4 / 120 of a radian a radian: at 0.1 the vibration of a 12 s
# swing of a 1e8 N rope (some 3 500 periods) drifts by about 0.02 rad.
MICRO_OMEGA_H = 0.1
MAX_MICRO = 256  # micro-steps a substep at most (about 20 µs); beyond, the rope projects
TAUT_TOL = 1e-9  # a micro-step that starts this close below the rest length (relative) is not slack
FREE_FALL_TOL = 1e-9  # relative: rounding, far below any contact's push or impulse


@kernel
def micro_steps(w1: float, span: float, stiffness: float, damping: float, h: float) -> int:
    """Micro-steps for a time ``h`` of a rope of rest length ``span`` (EA ``stiffness``, ``damping``
    N·s) pulling a body of inverse mass ``w1``; 0: too many, project instead."""
    if not (span > 0.0 and stiffness > 0.0 and w1 > 0.0 and h > 0.0):
        return 0
    rate = max(math.sqrt(stiffness / span * w1), damping / span * w1)
    n = math.ceil(h * rate / MICRO_OMEGA_H)
    if not (n <= MAX_MICRO):  # (NaN too)
        return 0
    return max(int(n), 1)


@kernel
def _pull(x: float, y: float, vx: float, vy: float, qx: float, qy: float, rest: float, k: float, c: float,
          w1: float) -> tuple[float, float]:
    """The segment's pull per unit of the body's mass (inverse mass ``w1``) on a body at (x, y)
    moving at (vx, vy), from the static point q: a slack rope neither pushes nor damps, and a taut
    one only pulls."""
    dx, dy = x - qx, y - qy
    r = math.sqrt(dx * dx + dy * dy)
    if not (r > rest):
        return 0.0, 0.0
    inv = 1.0 / r
    nx, ny = dx * inv, dy * inv
    t = k * (r - rest) + c * (vx * nx + vy * ny)
    if not (t > 0.0):
        return 0.0, 0.0
    t *= w1
    return -t * nx, -t * ny


@kernel
def integrate_pinned(q: complex, p: complex, v: complex, f: complex, w1: float, rest: float, span: float,
                     stiffness: float, damping: float, d: float, n: int,
                     event: np.ndarray) -> tuple[complex, complex, int, bool]:
    """The body (inverse mass ``w1``) from position ``p`` and velocity ``v`` under the constant
    acceleration ``f`` and the pull of the segment of ``rest`` from the static point ``q`` (its
    stretch spread over the rope's ``span``: k = EA / span), for ``n`` RK4 micro-steps of ``d``.
    A micro-step that takes a slack rope taut, or one on its rest length moving outwards, is a
    catch: it ends on the rest length with the outward speed gone.

    ``event`` (ex, ey, sigma, beta): with sigma ≠ 0, stop after the first micro-step that ends
    with sigma·(e × (x − q)) + beta·|x − q| < 0 (the segment past a corner in the direction e,
    or unwound past the line of e). Returns (position, velocity, micro-steps done, whether the
    event stopped it).
    """
    k, c = stiffness / span, damping / span
    qx, qy = q.real, q.imag
    x, y, vx, vy = p.real, p.imag, v.real, v.imag
    fx, fy = f.real, f.imag
    ex, ey, sigma, beta = event[0], event[1], event[2], event[3]
    hd, sd = 0.5 * d, d / 6.0
    slack_below = rest * (1.0 - TAUT_TOL)
    r = math.sqrt((x - qx) ** 2 + (y - qy) ** 2)
    for i in range(n):
        slack = r < slack_below or (r <= rest and vx * (x - qx) + vy * (y - qy) > 0.0)
        px1, py1 = _pull(x, y, vx, vy, qx, qy, rest, k, c, w1)
        ax1, ay1 = fx + px1, fy + py1
        x2, y2, vx2, vy2 = x + hd * vx, y + hd * vy, vx + hd * ax1, vy + hd * ay1
        px2, py2 = _pull(x2, y2, vx2, vy2, qx, qy, rest, k, c, w1)
        ax2, ay2 = fx + px2, fy + py2
        x3, y3, vx3, vy3 = x + hd * vx2, y + hd * vy2, vx + hd * ax2, vy + hd * ay2
        px3, py3 = _pull(x3, y3, vx3, vy3, qx, qy, rest, k, c, w1)
        ax3, ay3 = fx + px3, fy + py3
        x4, y4, vx4, vy4 = x + d * vx3, y + d * vy3, vx + d * ax3, vy + d * ay3
        px4, py4 = _pull(x4, y4, vx4, vy4, qx, qy, rest, k, c, w1)
        ax4, ay4 = fx + px4, fy + py4
        x += sd * (vx + 2.0 * vx2 + 2.0 * vx3 + vx4)
        y += sd * (vy + 2.0 * vy2 + 2.0 * vy3 + vy4)
        vx += sd * (ax1 + 2.0 * ax2 + 2.0 * ax3 + ax4)
        vy += sd * (ay1 + 2.0 * ay2 + 2.0 * ay3 + ay4)
        dx, dy = x - qx, y - qy
        r = math.sqrt(dx * dx + dy * dy)
        if slack and r > rest:  # the catch
            nx, ny = dx / r, dy / r
            x, y = qx + rest * nx, qy + rest * ny
            dx, dy = x - qx, y - qy
            r = math.sqrt(dx * dx + dy * dy)
            out = vx * nx + vy * ny
            if out > 0.0:
                vx -= out * nx
                vy -= out * ny
        if sigma != 0.0 and sigma * (ex * dy - ey * dx) + beta * r < 0.0:
            return complex(x, y), complex(vx, vy), i + 1, True
    return complex(x, y), complex(vx, vy), n, False


@kernel
def in_free_fall(a: complex, v1: complex, v0: complex, h: float, a0: complex, g: complex) -> bool:
    """Whether pymunk's substep was free fall continuing the rope's last one: it started where the
    rope left the avatar (the start ``a - h·v1`` of the avatar predicted at ``a`` with velocity
    ``v1`` is ``a0``) and added nothing but gravity ``g`` to the velocity ``v0`` (to rounding).
    Anything else is projected, not flown: a body moved in between (a teleport, a contact's
    positional correction) would turn the jump into elastic energy, and a contact's impulse, solved
    before the rope pulled, is no constant acceleration."""
    p = a - h * v1
    if not (abs(p.real - a0.real) + abs(p.imag - a0.imag) <= FREE_FALL_TOL * (1.0 + abs(a0.real) + abs(a0.imag))):
        return False
    f = (v1 - v0) / h - g
    return abs(f.real) + abs(f.imag) <= FREE_FALL_TOL * (1.0 + abs(g.real) + abs(g.imag))


@kernel
def multiplier(q: complex, x: complex, rest: float, span: float, stiffness: float, h: float) -> float:
    """The projection's multiplier that holds the flight's stretch (EA / span · stretch · h²): the
    warm start of a projection after the flight (the contact rounds), so that it keeps the tension."""
    s = abs(x - q) - rest
    return stiffness / span * s * h * h if s > 0.0 else 0.0


NO_EVENT = np.zeros(4)  # integrate_pinned's event argument: run every micro-step


def warm_up() -> None:
    """Compile, or load from numba's cache, the kernels with the argument types of the rope's calls."""
    n = micro_steps(0.2, 0.7, 2e4, 200.0, 1 / 240)
    integrate_pinned(0j, 0.6 - 0.5j, 0.1 + 0.2j, -9.81j, 0.2, 0.7, 0.7, 2e4, 200.0, 1 / 240 / n, n, NO_EVENT)
    in_free_fall(0.6 - 0.5j, 0.1 + 0.2j, 0.1 + 0.24j, 1 / 240, 0.6 - 0.5j, -9.81j)
    multiplier(0j, 0.6 - 0.5j, 0.7, 0.7, 2e4, 1 / 240)
