"""Reference scenes, defined once and shared by the tests and the benchmarks.

Each builds a World in a plain walled box (no obstacles near the rope unless
the scene is about obstacles) so that what is measured is the rope model.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .core.level import Level
from .core.world import World

BOX_W, BOX_H, TILE = 40.0, 30.0, 0.5
ANCHOR = (20.0, 25.0)  # underside of the ceiling slab in open_box()


def open_box(extra_solid: list[tuple[int, int]] | None = None) -> Level:
    """A 40 m x 30 m walled box with a ceiling slab whose underside is at y = 25 m.

    ``extra_solid`` adds solid tiles given as (col, row), rows counted from the bottom.
    """
    cols, rows = int(BOX_W / TILE), int(BOX_H / TILE)
    solid = np.zeros((rows, cols), dtype=bool)
    solid[0, :] = True
    solid[:, 0] = True
    solid[:, -1] = True
    solid[-1, :] = True
    slab_row = int(ANCHOR[1] / TILE)  # the slab's bottom row: its underside is y = 25
    solid[slab_row:slab_row + 2, 10:cols - 10] = True
    for c, r in extra_solid or []:
        solid[r, c] = True
    return Level.from_grid(solid, TILE, spawn=(BOX_W / 2, TILE + 0.5))


def lattice_level(n: int) -> Level:
    """n x n tiles of 0.5 m: walls, a ceiling slab at the top left (underside at y = (n - 4) / 2)
    and pegs on a lattice, kept out of the 10 m x 10 m corner under the slab where a rope hangs
    from (6, (n - 4) / 2): a level of many blocks (the level-size benchmark's)."""
    g = np.zeros((n, n), dtype=bool)
    g[0, :] = g[-1, :] = True
    g[:, 0] = g[:, -1] = True
    top = n - 4
    g[top:top + 2, 4:20] = True
    yy, xx = np.mgrid[0:n, 0:n]
    lattice = (yy % 4 == 2) & (xx % 4 == 2)
    near = (xx < 24) & (yy > top - 24)
    g |= lattice & ~near
    return Level.from_grid(g, 0.5, spawn=(6.0, top * 0.5 - 6.0))


def pendulum(kind: str, length: float = 6.0, angle_deg: float = 60.0,
             params: Mapping[str, Any] | None = None, level: Level | None = None,
             anchor: tuple[float, float] = ANCHOR) -> World:
    """The avatar released from rest on a taut rope at ``angle_deg`` from the vertical."""
    th = math.radians(angle_deg)
    start = (anchor[0] + length * math.sin(th), anchor[1] - length * math.cos(th))
    world = World(level or open_box(), {"rope.type": kind, **(params or {})}, start)
    res = world.attach(anchor)
    if not res.ok:
        raise RuntimeError(f"pendulum scene: {res.reason}")
    world.pop_events()
    return world


def hanging(kind: str, length: float = 6.0, params: Mapping[str, Any] | None = None) -> World:
    """The avatar hanging at rest straight below the anchor on a rope of rest length ``length``."""
    return pendulum(kind, length, 0.0, params)


def exact_period(length: float, gravity: float, angle_deg: float) -> float:
    """Large-amplitude pendulum period T = 4·sqrt(L/g)·K(sin(θ0/2)) (point mass, massless rod)."""
    from scipy.special import ellipk

    k = math.sin(math.radians(angle_deg) / 2)
    return 4.0 * math.sqrt(length / gravity) * float(ellipk(k * k))


def measured_period(xs: np.ndarray, dt: float) -> float:
    """Mean period from the downward zero crossings of x(t) (linear interpolation)."""
    s = np.sign(xs)
    idx = np.where((s[:-1] > 0) & (s[1:] <= 0))[0]
    tc = (idx + xs[idx] / (xs[idx] - xs[idx + 1])) * dt
    return float(np.mean(np.diff(tc))) if len(tc) > 1 else float("nan")


def hooke_stretch(length: float, avatar_mass: float, rope_mass: float, stiffness: float,
                  gravity: float, segments: int) -> float:
    """Static stretch of a hanging chain: segment j carries the avatar plus the points below it.

    The rope's mass is lumped in ``segments - 1`` interior points of rope_mass/segments each
    (the anchor end's share rests on the anchor). Each segment of rest l = length/segments
    stretches by T_j·l/EA.
    """
    m = rope_mass / segments
    seg = length / segments
    # segment j (0 = at the anchor) carries the avatar and the interior points j+1 .. segments-1
    below = np.arange(segments - 1, -1, -1)  # points below segment j
    tension = gravity * (avatar_mass + m * below)
    return float(np.sum(tension * seg / stiffness))


# --- scenes added for the benchmarks (bench/) ------------------------------------------------
PEG_TILE = (43, 46)  # (col, row) in open_box(): the block [21.5, 22] x [23, 23.5]
PEG_CORNER = (21.5, 23.0)  # its bottom-left corner, the one a swing to the right meets first


def peg_pendulum(kind: str = "straight", length: float = 6.0, angle_deg: float = -50.0,
                 params: Mapping[str, Any] | None = None, options=None) -> World:
    """A pendulum released from the left whose rope catches on a peg right of and below the anchor.

    The release height (y = 25 - 6·cos 50° = 21.14 m) is below the peg (y >= 23), so after the
    rope wraps the peg's bottom-left corner the avatar swings on the short radius up to its
    release height and back, unwraps, and swings to the release height on the left.
    """
    th = math.radians(angle_deg)
    start = (ANCHOR[0] + length * math.sin(th), ANCHOR[1] - length * math.cos(th))
    world = World(open_box([PEG_TILE]), {"rope.type": kind, **(params or {})}, start, options=options)
    res = world.attach(ANCHOR)
    if not res.ok:
        raise RuntimeError(f"peg_pendulum scene: {res.reason}")
    world.pop_events()
    return world


def pinned_chain(kind: str, end: tuple[float, float], length: float = 6.0,
                 params: Mapping[str, Any] | None = None) -> World:
    """A chain rope of rest length ``length`` between ANCHOR and a fixed point ``end``.

    The avatar is the far end, made kinematic (infinite mass: the rope solver gives it weight 0)
    and moved to ``end``. The rope is created hanging straight down (uniform segments) and its
    interior points are left there: callers place them (e.g. on a reference shape).
    """
    import pymunk

    world = pendulum(kind, length, 0.0, params)
    body = world.avatar.body
    body.body_type = pymunk.Body.KINEMATIC
    body.position = tuple(map(float, end))
    body.velocity = (0.0, 0.0)
    return world
