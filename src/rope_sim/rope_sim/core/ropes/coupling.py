"""How a rope's end pushes and pulls the body it is attached to (crates, levers, platforms).

The ropes are position-based: a projection moves the rope's points, and velocities follow the
moves (Δv = Δx / h). A point fixed to a rigid body takes part in the projection with the
body's *effective inverse mass at that point along the constraint direction* n,

    w = 1/m + (r × n)² / I        (r: from the centre of gravity to the point)

which is exact for the motion along n (the direction the rope pulls) and neglects the
coupling to the perpendicular direction that rotation brings: a good approximation for a rope,
which only ever pulls along n. Kinematic and static bodies have w = 0: they move the rope but
are not moved by it.

The projection's correction of that point, Δx, is the positional impulse P = Δx / w applied at
the point: the body moves by P/m and turns by (r × P)/I, and its velocity changes by P/h
(linear) and (r × P)/(I h) (angular) -- so linear momentum is exchanged exactly (the rope gets
-P), and the angular part is consistent with the same approximation.
"""
from __future__ import annotations

import math

import numpy as np
import pymunk


def is_dynamic(body: pymunk.Body) -> bool:
    return body.body_type == pymunk.Body.DYNAMIC


def point_inverse_mass(body: pymunk.Body, point, n) -> float:
    """Effective inverse mass of ``body`` at world ``point`` along unit vector ``n`` (0 if not dynamic)."""
    if not is_dynamic(body):
        return 0.0
    w = 1.0 / body.mass
    moment = body.moment
    if math.isfinite(moment) and moment > 0.0:
        c = body.local_to_world(body.center_of_gravity)
        rx, ry = float(point[0]) - c.x, float(point[1]) - c.y
        rn = rx * float(n[1]) - ry * float(n[0])
        w += rn * rn / moment
    return w


def inverse_moment(body: pymunk.Body) -> float:
    """1 / I, or 0 for a body that does not turn (infinite or no moment)."""
    moment = body.moment
    return 1.0 / moment if math.isfinite(moment) and moment > 0 else 0.0


def bodies_inverse_mass(inv_m: np.ndarray, inv_i: np.ndarray, gl: np.ndarray, ga: np.ndarray) -> float:
    """Effective inverse mass of several bodies along one constraint, Σ |gl|²/m + ga²/I, where
    body k's share of the constraint's gradient is ``gl[k]`` (linear, complex x + iy, summed over
    its points) and ``ga[k]`` (angular: r × g summed over its points). For one point and a unit
    direction n this is point_inverse_mass's 1/m + (r × n)²/I."""
    return float(np.sum(inv_m * np.abs(gl) ** 2 + inv_i * ga ** 2))


def apply_correction(body: pymunk.Body, point, p_impulse, v_impulse, h: float) -> None:
    """Move and push ``body`` as a positional impulse ``p_impulse`` (kg·m) and a velocity impulse
    ``v_impulse`` (N·s) at world ``point`` would. ``v_impulse`` normally is p_impulse / h plus a
    damping impulse. Does nothing for a non-dynamic body."""
    if not is_dynamic(body):
        return
    px, py = float(p_impulse[0]), float(p_impulse[1])
    jx, jy = float(v_impulse[0]), float(v_impulse[1])
    m = body.mass
    c = body.local_to_world(body.center_of_gravity)
    rx, ry = float(point[0]) - c.x, float(point[1]) - c.y
    pos, vel = body.position, body.velocity
    body.position = (pos.x + px / m, pos.y + py / m)
    body.velocity = (vel.x + jx / m, vel.y + jy / m)
    moment = body.moment
    if math.isfinite(moment) and moment > 0.0:
        body.angle = body.angle + (rx * py - ry * px) / moment
        body.angular_velocity = body.angular_velocity + (rx * jy - ry * jx) / moment
