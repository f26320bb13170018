"""The World: a level, the avatar, at most one rope, and a fixed-step clock.

``World.step()`` runs one frame of 1/``physics.rate`` seconds in named stages,
in order (as Box2D's b2World_Step does):

1. commands: jump and reel from the held input;
2. substeps: avatar control -> rope forces -> platform velocities -> ``space.step(h)`` -> rope
   projection;
3. bookkeeping: ground contacts, rope events, breaking, fault detection.

Level objects (crates, platforms, conveyors, levers; see objects.py) are built from the level's
object layer; a level without any builds nothing and costs nothing in the step.

Everything a user can do goes through a method here (``set_input``, ``fire``,
``release``, ``set_params``, ``reset``), so the scenario runner, the ROS nodes
and the replay tool drive the same code. Nothing here imports ROS or Rerun.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np
import pymunk

from .avatar import Avatar
from .level import Level
from .objects import build_objects
from .params import core_defaults, validate_updates
from .ropes import ROPE_TYPES
from .ropes.base import CAT_LEVEL, SOLID_MASK, Anchor, RopeContext
from .ropes.body_io import get_position, get_velocity
from .ropes.contact import BlockSet
from .space_step import step_space

INPUT_LIMIT = 1e3  # |input| above this is garbage, not a stronger press
WINCH_SLIP_WEIGHTS = 20.0  # the winch slips above this many avatar weights of tension
STANDARD_GRAVITY = 9.80665
REEL_RAMP = 0.2  # s for the winch to reach full reel speed, or to stop: no jolt on an elastic rope
ATTACH_TOLERANCE = 0.05  # m: how far from a solid surface rope_at_start may put an anchor


@dataclass
class FireResult:
    ok: bool
    reason: str  # "" when ok
    direction: tuple[float, float]
    anchor: tuple[float, float] | None = None
    length: float | None = None

    def message(self) -> str:
        if self.ok:
            return (f"attached at ({self.anchor[0]:.3f}, {self.anchor[1]:.3f}) m, "
                    f"length {self.length:.3f} m")
        return f"rejected: {self.reason}"


@dataclass
class WorldOptions:
    """Switches for the work a scene may skip; the benchmarks compare them on and off."""

    merge_tiles: bool = True  # few merged static shapes instead of one per tile
    allow_sleep: bool = True  # a resting avatar (without a rope) may sleep
    corner_query: str = "grid"  # straight rope: 'grid' spatial query or 'scan' of all corners
    skip_rest: bool = True  # a frame that would repeat the last one exactly is skipped (rope at rest, avatar asleep)


class World:
    def __init__(self, level: Level, params: Mapping[str, Any] | None = None,
                 avatar_start: tuple[float, float] | None = None, options: WorldOptions | None = None):
        self.level = level
        self.options = options or WorldOptions()
        self._params = validate_updates(core_defaults(), dict(params or {}))
        self._params_view: tuple | None = None  # (params, its read-only view), see params
        self.space = pymunk.Space()
        self.space.collision_slop = 0.002  # metres (pymunk's default 0.1 is pixel-scale)
        self.space.iterations = 10
        self.space.gravity = (0.0, -self._params["gravity"])
        self._add_level_shapes()
        self.objects = build_objects(self.space, level)  # None when the level has no objects
        statics = tuple(self.objects.static_blocks) if self.objects is not None else ()
        self.block_set = BlockSet(self.level.blocks + statics)
        self.spawn = tuple(map(float, avatar_start)) if avatar_start is not None else tuple(level.spawn)
        self.avatar = Avatar(self.space, self.spawn, self._params["avatar.size"], self._params["avatar.mass"])
        self.rope = None
        self.t = 0.0
        self.steps = 0
        self.rest_frames = 0  # frames skipped because they would have repeated the last one
        self._last_frame: tuple = (None, None, None)  # (params, rope, avatar) the last frame stepped with
        self._move = (0.0, 0.0)
        self._jump = False
        self._reel_rate = 0.0  # m/s, the winch's current speed (+ pays out)
        self._events: list[dict] = []
        # Commands since the last step, and those the last step ran with: what a recording
        # needs to re-simulate a session exactly (see replay).
        self._actions: list[list] = []
        self.last_commands: dict = {"move": [0.0, 0.0], "jump": False, "actions": []}
        self.last_fire: dict | None = None  # for drawing the aim line
        self._corners = None
        self.bounds = (-1.0, -1.0, level.width + 1.0, level.height + 1.0)
        self._update_sleep()
        self.baseline_counts = self.counts()

    # --- construction -----------------------------------------------------------
    def _add_level_shapes(self) -> None:
        blocks = self.level.blocks if self.options.merge_tiles else self.level.tile_blocks()
        filt = pymunk.ShapeFilter(categories=CAT_LEVEL)
        body = self.space.static_body
        shapes = []
        for b in blocks:
            s = pymunk.Poly(body, [(b.x0, b.y0), (b.x1, b.y0), (b.x1, b.y1), (b.x0, b.y1)])
            s.friction = 0.8
            s.elasticity = 0.0
            s.filter = filt
            shapes.append(s)
        self.space.add(*shapes)
        self.level_shapes = shapes

    @property
    def corners(self):
        if self._corners is None:
            from .corners import CornerIndex
            pts = self.level.corners()
            if self.objects is not None and self.objects.static_blocks:
                pts = np.vstack((pts, self.objects.static_corners()))  # conveyors wrap like blocks
            self._corners = CornerIndex(pts, self.level.tile_size,
                                        scan=self.options.corner_query == "scan")
        return self._corners

    # --- parameters -------------------------------------------------------------
    @property
    def params(self) -> Mapping[str, Any]:
        view = self._params_view  # (one read-only view per parameter set: bare loops read it every frame)
        if view is None or view[0] is not self._params:
            view = self._params_view = (self._params, MappingProxyType(self._params))
        return view[1]

    @property
    def dt(self) -> float:
        return 1.0 / self._params["physics.rate"]

    def set_params(self, updates: Mapping[str, Any]) -> list[str]:
        """Validate and apply parameter changes, all or nothing (ParamError on reject)."""
        merged = validate_updates(self._params, updates)
        changed = [k for k in updates if merged[k] != self._params[k]]
        if changed:
            self._actions.append(["set", {k: merged[k] for k in changed}])
        self._params = merged
        self.space.gravity = (0.0, -merged["gravity"])
        self.avatar.mass = merged["avatar.mass"]
        if self.rope is not None:
            self.rope.apply_params(merged)
        for name in changed:
            self._emit("param_changed", name=name, value=merged[name])
        return changed

    # --- input --------------------------------------------------------------------
    def apply_commands(self, commands: Mapping[str, Any]) -> None:
        """Replay one step's ``last_commands`` (as recorded) before calling step()."""
        for action in commands.get("actions", []):
            kind = action[0]
            if kind == "set":
                self.set_params(action[1])
            elif kind == "fire":
                self.set_input(*action[1], commands["jump"])
                self.fire()
            elif kind == "attach":
                self.attach(action[1])
            elif kind == "release":
                self.release()
            elif kind == "reset":
                self.reset()
        self.set_input(*commands["move"], commands["jump"])

    def set_input(self, move_x: float = 0.0, move_y: float = 0.0, jump: bool = False) -> str | None:
        """Set the held input. Returns None, or why the input was ignored (it then changes nothing)."""
        try:
            mx, my = float(move_x), float(move_y)
        except (TypeError, ValueError):
            return f"input is not numeric: {move_x!r}, {move_y!r}"
        if not (math.isfinite(mx) and math.isfinite(my)):
            return f"non-finite input ({mx}, {my})"
        if abs(mx) > INPUT_LIMIT or abs(my) > INPUT_LIMIT:
            return f"input out of range ({mx:g}, {my:g}); expected -1..1"
        self._move = (max(-1.0, min(1.0, mx)), max(-1.0, min(1.0, my)))
        self._jump = bool(jump)
        return None

    @property
    def move(self) -> tuple[float, float]:
        return self._move

    def aim(self) -> tuple[float, float]:
        """Unit fire direction: the held arrows (8 directions), else the facing."""
        sx = (self._move[0] > 0.5) - (self._move[0] < -0.5)
        sy = (self._move[1] > 0.5) - (self._move[1] < -0.5)
        if sx == 0 and sy == 0:
            return (float(self.avatar.facing), 0.0)
        n = math.hypot(sx, sy)
        return (sx / n, sy / n)

    # --- rope commands --------------------------------------------------------------
    def fire(self) -> FireResult:
        """Fire a rope along aim(); replaces an existing rope when it attaches."""
        self._actions.append(["fire", list(self._move)])  # the aim depends on the move held now
        d = self.aim()
        p = self.avatar.body.position
        start = (p.x, p.y)
        lo, hi = self._params["rope.min_length"], self._params["rope.max_length"]
        reach = max(hi, self.level.width + self.level.height) * 2.0
        end = (start[0] + d[0] * reach, start[1] + d[1] * reach)
        hit = self.space.segment_query_first(start, end, 0.0, pymunk.ShapeFilter(mask=SOLID_MASK))
        self.last_fire = {"t": self.t, "start": start,
                          "end": (start[0] + d[0] * hi, start[1] + d[1] * hi), "hit": None}
        if hit is None:
            return self._reject(d, "nothing hit")
        dist = hit.alpha * reach
        if dist > hi:
            return self._reject(d, f"too far: first block at {dist:.2f} m, max_length {hi:g} m")
        if dist < lo:
            return self._reject(d, f"too near: first block at {dist:.2f} m, min_length {lo:g} m")
        point = (hit.point.x, hit.point.y)
        self.last_fire["hit"] = point
        if self.rope is not None:
            self._remove_rope("replaced")
        self._attach(Anchor.at(hit.shape.body, point), dist)
        return FireResult(True, "", d, point, dist)

    def attach(self, anchor_point) -> FireResult:
        """Create a rope from the avatar to a point on a solid surface (scenario ``rope_at_start``)."""
        ax, ay = map(float, anchor_point)
        self._actions.append(["attach", [ax, ay]])
        q = self.space.point_query_nearest((ax, ay), ATTACH_TOLERANCE, pymunk.ShapeFilter(mask=SOLID_MASK))
        p = self.avatar.body.position
        d = (ax - p.x, ay - p.y)
        dist = math.hypot(*d)
        if q is None:
            return self._reject(d, f"anchor ({ax}, {ay}) is not on a block's surface")
        if dist < 1e-3:
            return self._reject(d, "anchor coincides with the avatar")
        # The rope starts straight: it must not start inside a block (fire() has this by construction).
        keep = 1 - 2 * ATTACH_TOLERANCE / dist
        short = ((ax - p.x) * keep + p.x, (ay - p.y) * keep + p.y)
        if dist > 4 * ATTACH_TOLERANCE and self.space.segment_query_first(
                (p.x, p.y), short, 0.0, pymunk.ShapeFilter(mask=SOLID_MASK)) is not None:
            return self._reject(d, f"the straight line from the avatar to ({ax}, {ay}) passes through a block")
        if self.rope is not None:
            self._remove_rope("replaced")
        self._attach(Anchor.at(q.shape.body, (ax, ay)), dist)
        return FireResult(True, "", (d[0] / dist, d[1] / dist), (ax, ay), dist)

    def _reject(self, d, reason: str) -> FireResult:
        self._emit("rope_rejected", reason=reason, direction=list(d))
        return FireResult(False, reason, tuple(d))

    def _attach(self, anchor: Anchor, length: float) -> None:
        kind = self._params["rope.type"]
        ctx = RopeContext(space=self.space, avatar=self.avatar.body, params=lambda: self._params,
                          corners=self.corners if kind == "straight" else None, blocks=self.block_set,
                          emit=self._emit, bounds=self.bounds, grip=self.avatar.grip,
                          objects=self.objects, partners=self._partner_shapes())
        self.avatar.body.activate()
        if anchor.body.body_type == pymunk.Body.DYNAMIC:
            anchor.body.activate()  # a sleeping crate must feel the rope
        self.rope = ROPE_TYPES[kind](ctx, anchor, length, self._params)
        self._update_sleep()
        a = anchor.world()
        self._emit("rope_attached", type=kind, anchor=[float(a[0]), float(a[1])], length=float(length))

    def _partner_shapes(self) -> int:
        """The shapes of the space that the block set and the objects stand for, and the avatar's:
        a chain rope's points can hit no other (RopeContext.partners)."""
        objects = len(self.objects.shapes) if self.objects is not None else 0
        return len(self.level_shapes) + objects + len(self.avatar.body.shapes)

    def release(self) -> bool:
        """Let go of the rope; the avatar keeps its momentum. False when there was none."""
        self._actions.append(["release"])
        return self._remove_rope("released")

    def _remove_rope(self, reason: str) -> bool:
        if self.rope is None:
            return False
        self.rope.remove()
        self.rope = None
        self._update_sleep()
        self._emit("rope_released", reason=reason)
        return True

    def reset(self) -> None:
        """Respawn the avatar at the spawn point and remove the rope."""
        self._actions.append(["reset"])
        self._respawn()
        if self.objects is not None:
            self.objects.reset()

    def _respawn(self) -> None:
        if self.rope is not None:
            self._remove_rope("reset")
        self.avatar.remove()
        self.avatar = Avatar(self.space, self.spawn, self._params["avatar.size"], self._params["avatar.mass"])
        self._move, self._jump = (0.0, 0.0), False
        self._emit("reset", position=list(self.spawn))

    def _update_sleep(self) -> None:
        # pymunk knows nothing of our rope constraints: nothing may sleep while a rope exists.
        asleep_ok = self.options.allow_sleep and self.rope is None
        self.space.sleep_time_threshold = 0.5 if asleep_ok else float("inf")

    # --- stepping -------------------------------------------------------------------
    def step(self, frames: int = 1) -> None:
        for _ in range(frames):
            self._step_frame()

    def _step_frame(self) -> None:
        p = self._params
        dt = 1.0 / p["physics.rate"]
        rope = self.rope
        n = p["physics.substeps"]
        if rope is not None:  # a fast, fine chain asks for more (ChainRope.substeps_needed)
            n = max(n, rope.substeps_needed(dt))
        h = dt / n
        objects = self.objects
        repeats = self._frame_repeats(rope, n)
        self.last_commands = {"move": list(self._move), "jump": self._jump, "actions": self._actions}
        self._actions = []
        self._last_frame = (p, rope, self.avatar)
        if repeats:
            self.t += dt
            self.steps += 1
            self.rest_frames += 1
            return
        # 1. commands
        if self._jump:
            self.avatar.jump(p)
        if rope is not None:
            self._reel(rope, dt)
            rope.pre_frame(dt)
        # 2. substeps
        on_rope = rope is not None
        peak = 0.0  # the highest tension of the frame's substeps: a jerk snaps a rope too
        for _ in range(n):
            self.avatar.control(h, self._move[0], p, on_rope)
            if rope is not None:
                rope.pre_substep(h)
            if objects is not None:
                objects.pre_substep(h)
            step_space(self.space, h)
            if rope is not None:
                rope.post_substep(h)
                tension = rope.tension
                if tension > peak:  # (max() without the call: the same value, NaN included)
                    peak = tension
        # 3. bookkeeping
        self.avatar.update_contacts()
        self.t += dt
        self.steps += 1
        if rope is not None:
            rope.post_frame(dt)
            self._check_rope(rope, peak)
        self._check_avatar()
        if objects is not None:
            self._check_objects(objects)

    def _frame_repeats(self, rope, substeps: int) -> bool:
        """Whether this frame would repeat the last one exactly, so stepping it changes nothing:
        nothing held, reeled, fired or set since, no level objects (they move on their own), no
        body moved from outside, and either a chain at rest (every substep of the last frame
        reused its settled result, ropes/rest.py) or, without a rope, the avatar asleep (pymunk
        steps no sleeping body, and its control sets nothing while no arrow is held). A frame
        depends on nothing else (not on the time)."""
        if not (self.options.skip_rest and self.objects is None):
            return False
        if self._actions or self._jump or self._move != (0.0, 0.0) or self._reel_rate != 0.0:
            return False
        last = self._last_frame
        if last[0] is not self._params or last[1] is not rope or last[2] is not self.avatar:
            return False
        if rope is None:
            return self.avatar.body.is_sleeping
        at_rest = getattr(rope, "at_rest", None)
        return at_rest is not None and at_rest(substeps)

    def _reel(self, rope, dt: float) -> None:
        """Up pays out, down reels in, within [min, max]. The winch ramps its speed up and down
        within REEL_RAMP and slows before a limit, so an elastic rope is not jerked."""
        p = self._params
        speed = p["rope.reel_speed"]
        lo, hi = p["rope.min_length"], p["rope.max_length"]
        rest = rope.rest_length
        slip = WINCH_SLIP_WEIGHTS * self.avatar.mass * STANDARD_GRAVITY
        if rope.tension > slip and rope.length > rest:
            # a slip clutch: above its limit the winch gives rope instead of winding up tension
            # (the avatar is wedged against a block, or the rope holds something it cannot move)
            self._reel_rate = 0.0
            rope.set_rest_length(min(rope.length, max(hi, rest)))
            return
        if speed <= 0.0 or (self._move[1] == 0.0 and self._reel_rate == 0.0):
            self._reel_rate = 0.0
            return
        accel = speed / REEL_RAMP
        target = self._move[1] * speed
        outwards = target > 0 or (target == 0 and self._reel_rate > 0)
        room = max(hi - rest if outwards else rest - lo, 0.0)
        cap = math.sqrt(2.0 * accel * room)  # the speed from which the winch can still stop in time
        target = max(-cap, min(cap, target))
        step = accel * dt
        rate = self._reel_rate + max(-step, min(step, target - self._reel_rate))
        self._reel_rate = rate = rate if abs(rate) > 1e-9 else 0.0
        # Clamp only in the direction of travel: a rope already outside the limits (they were
        # changed, or a scenario attached it so) is not snapped to them.
        new = rest + rate * dt
        if rate < 0:
            new = max(new, min(lo, rest))
        elif rate > 0:
            new = min(new, max(hi, rest))
        if new in (lo, hi):
            self._reel_rate = 0.0
        if new != rest:
            rope.set_rest_length(new)

    def _check_rope(self, rope, peak: float = 0.0) -> None:
        limit = self._params["rope.break_tension"]
        tension = max(peak, rope.tension)
        if limit > 0.0 and tension > limit:
            self._remove_rope("snapped")
            self._emit("rope_snapped", tension=float(tension), break_tension=float(limit))
            return
        reason = rope.fault()
        if reason is not None:
            self._remove_rope("fault")
            self._emit("rope_fault", reason=reason)

    def _check_avatar(self) -> None:
        body = self.avatar.body._body  # (body_io: pymunk's properties build a Vec2d per read)
        p, v = get_position(body), get_velocity(body)
        x0, y0, x1, y1 = self.bounds
        isfinite = math.isfinite
        bad = not (isfinite(p.x) and isfinite(p.y) and isfinite(v.x) and isfinite(v.y))
        if bad or not (x0 <= p.x <= x1 and y0 <= p.y <= y1):
            self._emit("avatar_fault", reason="non-finite avatar state" if bad else "avatar left the level")
            self._respawn()

    def _check_objects(self, objects) -> None:
        for i in objects.faults(self.bounds):
            body = objects.boxes[i][0]
            if self.rope is not None and any(a.body is body for a in self._rope_anchors()):
                self._remove_rope("fault")
                self._emit("rope_fault", reason="the rope's object left the level")
            name = objects.specs[objects.bodies.index(body)].name
            objects.respawn(i)
            self._emit("object_fault", name=name, reason="object left the level or went non-finite")

    def _rope_anchors(self) -> list:
        rope = self.rope
        return [rope.anchor] + [p.anchor for p in getattr(rope, "pivots", [])]

    # --- state ------------------------------------------------------------------------
    def _emit(self, kind: str, **data) -> None:
        self._events.append({"t": self.t, "kind": kind, **data})

    def pop_events(self) -> list[dict]:
        events, self._events = self._events, []
        return events

    def energy(self) -> float:
        """Total mechanical energy of avatar and rope (J), potential energy from y = 0."""
        g = self._params["gravity"]
        b = self.avatar.body
        v, m = b.velocity, b.mass  # (each read of a pymunk property builds a new Vec2d: read once)
        e = 0.5 * m * (v.x ** 2 + v.y ** 2) + m * g * b.position.y
        if self.rope is not None:
            e += self.rope.energy(g)
        if self.objects is not None:
            e += self.objects.energy(g)
        return float(e)

    def counts(self) -> dict[str, int]:
        return {"bodies": len(self.space.bodies), "shapes": len(self.space.shapes),
                "constraints": len(self.space.constraints)}

    def sample(self) -> dict:
        """The state in the scenario output's sample format."""
        rope = None
        if self.rope is not None:
            r = self.rope
            rope = {"type": r.kind, "points": np.asarray(r.points()).tolist(), "length": float(r.length),
                    "rest_length": float(r.rest_length), "tension": float(r.tension)}
        out = {"t": self.t, "avatar": self.avatar.state().as_dict(), "rope": rope}
        if self.objects is not None:
            out["objects"] = self.objects.state()
        return out
