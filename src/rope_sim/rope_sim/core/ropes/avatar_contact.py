"""The straight rope's push-out of the avatar from static blocks, asked of pymunk only near one.

The straight rope's projection moves the avatar after pymunk solved its contacts, so it can pull
the avatar into a block it is pressed against; StraightRope._contact_rounds then pushes it out
(``push_out``). Most substeps the avatar is in the air, far from any block: ``near`` answers
that from the level's block rectangles without asking pymunk, and keeps a box (``clear``) the
avatar's centre may roam without touching any block, so that answer is one comparison.
"""
from __future__ import annotations

import pymunk

from .base import SOLID_MASK, RopeContext

CLEAR_MARGIN = 1e-3  # m: the avatar's box must stay this far from every block to skip the push-out
NEAR_BOX = 1.0  # m: the blocks near the avatar are looked up again when it has moved this far


class AvatarPushOut:
    def __init__(self, ctx: RopeContext):
        self.ctx = ctx
        av = ctx.avatar.position
        x, y = av.x, av.y
        # the avatar's reach from its centre (its shapes' bounds)
        self.reach = max(max(b.right - x, x - b.left, b.top - y, y - b.bottom)
                         for b in (sh.cache_bb() for sh in ctx.avatar.shapes))
        self.clear: tuple | None = None  # (x0, y0, x1, y1): the centre there touches no block
        self._near: tuple | None = None  # (x0, y0, x1, y1, look-up x, y, blocks): the blocks near a box of centres

    def near(self, x: float, y: float) -> bool:
        """Whether the avatar centred at (x, y) may overlap a static block (False: it cannot)."""
        c = self.clear
        if c is not None and c[0] < x < c[2] and c[1] < y < c[3]:
            return False
        b = self.ctx.blocks
        if b is None or not len(b.x0):
            return b is None
        r, m = self.reach, NEAR_BOX
        near = self._near
        if near is None or not (near[0] < x < near[2] and near[1] < y < near[3]):
            # the blocks within 2m of the avatar's box centred here (the look-up point)
            idx = b.near(x - r - 2 * m, y - r - 2 * m, x + r + 2 * m, y + r + 2 * m)
            near = self._near = (x - m, y - m, x + m, y + m, x, y,
                                 [(float(b.x0[i]), float(b.y0[i]), float(b.x1[i]), float(b.y1[i])) for i in idx])
        # how far the avatar's box may move (in x and y alike) before it touches the nearest block:
        # a block not listed is at least 2m from the box at the look-up point, so 2m less the
        # centre's offset from there (at least m) from it now
        free = 2 * m - max(abs(x - near[4]), abs(y - near[5]))
        for x0, y0, x1, y1 in near[6]:
            free = min(free, max(x0 - (x + r), (x - r) - x1, y0 - (y + r), (y - r) - y1))
        free -= CLEAR_MARGIN
        if free <= 0.0:
            self.clear = None
            return True
        self.clear = (x - free, y - free, x + free, y + free)
        return False

    def push_out(self, x: float, y: float) -> bool:
        """Move the avatar (centred at x, y) out of static solids it overlaps; drop its velocity
        into them. Returns whether it moved."""
        if not self.near(x, y):
            return False
        ctx = self.ctx
        av = ctx.avatar
        slop = ctx.space.collision_slop
        moved = False
        for shape in av.shapes:
            for info in ctx.space.shape_query(shape):
                other = info.shape
                if other.body.body_type != pymunk.Body.STATIC or not (other.filter.categories & SOLID_MASK):
                    continue
                pts = info.contact_point_set.points
                if not pts:
                    continue
                depth = max(-pt.distance for pt in pts) - slop
                if depth <= 0.0:
                    continue
                n = info.contact_point_set.normal  # from the avatar into the solid
                p, v = av.position, av.velocity
                av.position = (p.x - n.x * depth, p.y - n.y * depth)
                vn = v.x * n.x + v.y * n.y
                if vn > 0.0:
                    av.velocity = (v.x - vn * n.x, v.y - vn * n.y)
                moved = True
        return moved
