"""Only the chain's points near something they can hit keep a collision shape in the space.

A rope point's circle collides with the level's blocks and the level's objects only (ROPE_FILTER),
yet Chipmunk updates and re-indexes every shape in its broadphase every substep, whether or not
anything is near it: at 200 links the points' shapes were about three quarters of ``space.step``
(docs/design/ropes.md). At the start of each frame (after anything was moved from outside, with
that frame's step) the gate measures each point's distance to the blocks and to the moving
objects' boxes, and keeps its shape in the space only within a reach that the point and the
objects cannot cross in two frames at their current speeds or falling from rest (with slack); a
shape out of the space is added back before anything can touch it. A point far from everything
collides with nothing either way, and its body, mass and motion do not depend on its shape, so
the motion is the same as with every shape in (tests/core/test_shape_gate.py). A shape that was
near something leaves only after LEAVE_FRAMES frames away, and a chain of fewer than MIN_POINTS
points keeps every shape in: below that the gate costs about what it saves.

The gate needs to know every shape a point could hit. ``RopeContext.partners`` counts the shapes
the blocks and objects stand for; when the space holds any other shape (a user added one: the
space's newest shape or its count changed), the gate opens for good and every shape stays in.
"""
from __future__ import annotations

import math

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib

from ..jit import kernel

REACH_SLACK = 0.25  # m of reach beyond what speed and gravity cover (a jerk, a push)
REACH_FRAMES = 2.0  # the frames of travel at the current speeds the reach covers
REACH_OUT = 2.0  # a shape leaves the space beyond this many reaches (hysteresis: no flicker)
LEAVE_FRAMES = 30  # frames in a row beyond REACH_OUT before a shape that was near leaves (adding one back costs ~10 µs)
MAX_REACH = 1e4  # m: a larger reach opens the gate (a level is smaller than this)
# A shorter chain keeps every shape in: the gate's own frame (about 3-5 µs, and ~10 µs to add a
# shape back) costs about what holding a few dozen shapes out saves (measured: docs/design/ropes.md).
MIN_POINTS = 64


@kernel
def gate_flips(x, inside, away, leave, reach_in, reach_out, rows, listed, start, nx, ny, ox, oy, cell, boxes,
               flips):
    """The points whose shape should enter or leave the space: point ``k + 1`` of the chain ``x``
    (complex positions viewed as float pairs: the anchor first, the avatar last, neither gated)
    has its shape in the space when ``inside[k]``; it enters when a block (``rows`` (4, n) x0, y0,
    x1, y1) or a moving box (``boxes`` (m, 4) lo x, lo y, hi x, hi y) lies within ``reach_in`` of
    it, and leaves when none has lain within ``reach_out`` for ``leave`` calls in a row (``away``
    counts them per point, from 0 whenever something is near). The blocks: with ``nx`` 0 those at
    ``listed``; else a BlockGrid's (``listed`` its blocks by cell from ``start``, ``nx`` × ``ny``
    cells of side ``cell`` from ``ox``, ``oy``), of which a point tests those in the cells its reach
    spans, so that it costs what is near it, not what the level holds. Writes the ``k`` to flip
    into ``flips`` and returns how many (a NaN point keeps its shape in)."""
    count = 0
    for k in range(inside.shape[0]):
        px, py = x[2 * k + 2], x[2 * k + 3]
        r = reach_out if inside[k] else reach_in
        want = px != px or py != py or near_box(px, py, r, boxes)
        if not want:
            if nx == 0:
                want = near_listed(px, py, r, rows, listed, 0, listed.shape[0])
            else:
                i0 = max(cell_of(px - r, ox, cell, nx), 0)
                i1 = min(cell_of(px + r, ox, cell, nx), nx - 1)
                j = max(cell_of(py - r, oy, cell, ny), 0)
                j1 = min(cell_of(py + r, oy, cell, ny), ny - 1)
                while not want and j <= j1 and i0 <= i1:
                    want = near_listed(px, py, r, rows, listed, start[j * nx + i0], start[j * nx + i1 + 1])
                    j += 1
        if want:
            away[k] = 0
            if not inside[k]:
                flips[count] = k
                count += 1
        elif inside[k]:
            away[k] += 1
            if away[k] >= leave:
                away[k] = 0
                flips[count] = k
                count += 1
    return count


@kernel
def near_listed(px, py, r, rows, listed, first, stop):
    """Whether one of the blocks ``listed[first:stop]`` of ``rows`` lies within ``r`` of the point."""
    for c in range(first, stop):
        b = listed[c]
        dx = max(rows[0, b] - px, px - rows[2, b], 0.0)
        dy = max(rows[1, b] - py, py - rows[3, b], 0.0)
        if dx * dx + dy * dy <= r * r:
            return True
    return False


@kernel
def cell_of(v, origin, cell, n):
    """The grid cell of coordinate ``v`` (finite), -1 below the grid, ``n`` above it (clipped as a
    float first: a huge coordinate would overflow the integer)."""
    return int(min(max(math.floor((v - origin) / cell), -1.0), float(n)))


@kernel
def near_box(px, py, r, boxes):
    """Whether one of the moving ``boxes`` (rows lo x, lo y, hi x, hi y) lies within ``r`` of the point."""
    for j in range(boxes.shape[0]):
        dx = max(boxes[j, 0] - px, px - boxes[j, 2], 0.0)
        dy = max(boxes[j, 1] - py, py - boxes[j, 3], 0.0)
        if dx * dx + dy * dy <= r * r:
            return True
    return False


_NO_BOXES = np.zeros((0, 4))
_NO_ROWS = np.zeros((4, 0))
_NO_INDEX = np.zeros(0, dtype=np.int64)


class ShapeGate:
    """Which of a chain's point shapes are in the space (``inside``, one per rope body)."""

    def __init__(self, count: int, partners: int | None):
        self.inside = np.ones(count, dtype=bool)
        self.partners = partners
        self.open = partners is None  # open: every shape stays in the space
        self._last = None  # the space's newest shape after the gate's last update (a user's new one is newer)
        self._flips = np.zeros(count, dtype=np.int64)
        # gate_flips' frames in a row with nothing near; a new point counts as long away (its shape
        # leaves at once if nothing is near: the wait is for shapes that were near something)
        self._away = np.full(count, LEAVE_FRAMES, dtype=np.int64)
        self._in = count

    # --- the rope's points come and go (reeling) --------------------------------------
    def insert(self, index: int, space: pymunk.Space) -> None:
        """A new point at ``index``, its shape just added to ``space`` (now the space's newest)."""
        self.inside = np.insert(self.inside, index, True)
        self._away = np.insert(self._away, index, LEAVE_FRAMES)
        self._flips = np.zeros(len(self.inside), dtype=np.int64)
        self._in += 1
        newest = reversed(space._shapes)
        shape, before = next(newest, None), next(newest, None)
        if before is self._last:  # (else another shape came first: the next update opens the gate)
            self._last = shape

    def remove(self, index: int, shape: pymunk.Shape, space: pymunk.Space) -> None:
        """Point ``index`` goes (reeling in): its shape leaves ``space`` if it is in."""
        if self.inside[index]:
            known = space._shapes
            newest = next(reversed(known), None) is shape
            space.remove(shape)
            self._in -= 1
            if newest and shape is self._last:  # (the one before it was there at the last update)
                self._last = next(reversed(known), None)
        self.inside = np.delete(self.inside, index)
        self._away = np.delete(self._away, index)
        self._flips = np.zeros(len(self.inside), dtype=np.int64)

    # --- once a frame ---------------------------------------------------------------------
    def update(self, space: pymunk.Space, shapes: list, x: np.ndarray, summary: tuple, dt: float,
               radius: float, blocks, objects) -> None:
        """Add or remove the shapes of the points of ``x`` (complex, the whole chain) whose
        distance to the blocks and objects crossed the reach this frame; ``summary`` is
        motion_kernels.state_summary of the chain (finite, its box, length, the fastest point's
        speed). With an unknown shape in the space the gate opens and every shape goes in."""
        if self.open:
            return
        finite, _, _, _, _, _, speed = summary
        # (pymunk's private dict, in the order shapes were added, and Chipmunk's getters: Space.shapes,
        # .collision_slop and .gravity cost more). A shape added since the last update is the newest,
        # one removed changes the count: either way the gate no longer knows every shape.
        known = space._shapes
        if (not finite or len(known) != self.partners + self._in
                or (self._last is not None and next(reversed(known), None) is not self._last)):
            self.open_up(space, shapes)  # (a rope about to fault keeps every shape in, too)
            return
        if len(self.inside) < MIN_POINTS:
            if self._in < len(self.inside):  # (reeled in below it: every shape back, the gate idle)
                self._put_back(space, shapes)
                self._last = next(reversed(known), None)
            return
        boxes, fastest = _NO_BOXES, 0.0
        if objects is not None and objects.boxes:
            boxes, fastest = _moving_boxes(objects)
        slop = lib.cpSpaceGetCollisionSlop(space._space)
        g = lib.cpSpaceGetGravity(space._space)
        travel = REACH_FRAMES * dt
        # what a point or an object at ``speed`` (or starting from rest under gravity) covers in that time
        reach = (radius + 2.0 * slop + travel * (speed + fastest) + 0.5 * math.hypot(g.x, g.y) * travel * travel
                 + REACH_SLACK)
        if not reach < MAX_REACH:  # (NaN too: something moves absurdly fast, keep every shape in)
            self.open_up(space, shapes)
            return
        far = REACH_OUT * reach
        flips = self._flips
        grid = None if blocks is None else blocks.grid
        if grid is not None:
            n = gate_flips(x.view(np.float64), self.inside, self._away, LEAVE_FRAMES, reach, far, grid.rows,
                           grid.blocks, grid.start, grid.nx, grid.ny, grid.ox, grid.oy, grid.cell, boxes, flips)
        else:
            rows, every = (_NO_ROWS, _NO_INDEX) if blocks is None else (blocks.rows, blocks.every)
            n = gate_flips(x.view(np.float64), self.inside, self._away, LEAVE_FRAMES, reach, far, rows, every,
                           _NO_INDEX, 0, 0, 0.0, 0.0, 1.0, boxes, flips)
        if n:
            inside = self.inside
            for k in flips[:n].tolist():
                if inside[k]:
                    space.remove(shapes[k])
                    self._in -= 1
                else:
                    space.add(shapes[k])
                    self._in += 1
                inside[k] = not inside[k]
        self._last = next(reversed(known), None)

    def count_in(self) -> int:
        """How many of the points' shapes are in the space."""
        return self._in

    def open_up(self, space: pymunk.Space, shapes: list) -> None:
        """Put every shape back in the space and keep them there."""
        self._put_back(space, shapes)
        self.open = True

    def _put_back(self, space: pymunk.Space, shapes: list) -> None:
        for k in np.flatnonzero(~self.inside):
            space.add(shapes[k])
        self.inside[:] = True
        self._away[:] = 0
        self._in = len(self.inside)


def _moving_boxes(objects) -> tuple[np.ndarray, float]:
    """The level's moving boxes (crates, platforms, levers) as (m, 4) lo x, lo y, hi x, hi y, each
    the box round the circle its corners turn in; and the fastest corner's speed."""
    out = np.empty((len(objects.boxes), 4))
    fastest = 0.0
    for j, (body, hw, hh) in enumerate(objects.boxes):
        p, v = body.position, body.velocity
        s = math.hypot(v.x, v.y) + math.hypot(hw, hh) * abs(body.angular_velocity)
        r = math.hypot(hw, hh)
        out[j] = (p.x - r, p.y - r, p.x + r, p.y + r)
        fastest = max(fastest, s)
    return out, fastest
