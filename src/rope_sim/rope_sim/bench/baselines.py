"""What the benchmarks run: our World behind a small common interface, and the baselines.

Every simulation the benchmarks drive is a ``Sim``: ``step()`` advances one frame of
``dt`` seconds; ``points()`` gives the rope's points from the anchor to the avatar as complex
numbers x + iy; ``energy()`` the total mechanical energy (J, potential from y = 0);
``failed`` is None or why the run stopped being meaningful (non-finite state, a fault event,
a body leaving the level). Only ``step()`` is timed.

Baselines (same masses and geometry as the core scene, their own loop):

- ``PymunkChain(joint="pin")``: the prototype's rigid rope: point masses joined by pymunk
  ``PinJoint`` distance joints, solved by Chipmunk's iterative solver (seed ch. 3: the engine's
  distance joints keep each pair at its creation distance).
- ``PymunkChain(joint="spring")``: a spring rope of pymunk ``DampedSpring`` constraints (k = EA/l,
  b = damping/l per segment): explicit in stiffness, as the seed's hand-written force law.
- ``Box2DChain``: the peer engine, Box2D 2.3 (PyPI ``box2d``) distance joints: rigid
  (``frequencyHz = 0``, Box2D's position-corrected joint) or soft (``frequencyHz`` and
  ``dampingRatio`` chosen per joint so that its stiffness is k = EA/l and its damping b = damping/l
  for the joint's effective mass).
- ``SeedStraight``: the seed's straight rope: one explicit spring (a pymunk ``DampedSpring``)
  from the last pivot to the avatar; per frame, when that segment crosses a block, a pivot is
  made at the first corner the sweep met; unwrap when the line from the avatar to the point
  before the last pivot no longer crosses a block (seed ch. 3, "Straight rope").

The seed's own spring formula runs in our core as ``rope.spring_method = 'explicit'`` (a
``CoreSim`` with that parameter), so it sees exactly our scene.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import pymunk

G = 9.81


# --------------------------------------------------------------------------------------------
# our core
class CoreSim:
    """A rope_sim World (scenes.*) as a Sim.

    ``bare=True`` steps the World's own pymunk space and rope in the loop a bare-space baseline
    runs (per frame the rope's preparation, per substep: the rope's forces, ``space.step``, the
    rope's projection; per frame its bookkeeping), without the World's per-frame glue (avatar
    control, reel, contact and event checks), so its cost compares like with like with a chain of
    pymunk or Box2D joints.
    Faults are then checked in ``check()``, outside the timed step, as World.step would.
    """

    def __init__(self, world, pinned_end: bool = False, bare: bool = False):
        self.world = world
        self.dt = world.dt
        self.failed: str | None = None
        self.pinned_end = pinned_end
        self.bounds = world.bounds
        self.bare = bare
        self.substeps_taken = 0

    def step(self, hook=None) -> None:
        """One frame; ``hook(k, h)`` (optional) is called before the first substep (k = 0, h = 0)
        and after substep k of length h (the position-only energy's samples)."""
        if not self.bare:
            if hook is not None:
                raise RuntimeError("a substep hook needs CoreSim(bare=True)")
            self.world.step()
            return
        w = self.world
        rope, space = w.rope, w.space
        p = w.params
        dt = self.dt
        n = max(p["physics.substeps"], rope.substeps_needed(dt))
        h = dt / n
        self.substeps_taken += n
        rope.pre_frame(dt)
        if hook is not None:
            hook(0, 0.0)
        for k in range(n):
            rope.pre_substep(h)
            space.step(h)
            rope.post_substep(h)
            if hook is not None:
                hook(k + 1, h)
        rope.post_frame(dt)
        w.t += dt
        w.steps += 1

    def check(self) -> str | None:
        """Fault check, called by the runner outside the timed step."""
        if self.failed:
            return self.failed
        if self.bare and self.world.rope is not None:
            reason = self.world.rope.fault()
            if reason is not None:
                self.failed = f"rope_fault: {reason}"
                return self.failed
            if _out_of(self.bounds, np.array([self.end()])):
                self.failed = "a body left the level"
                return self.failed
        for e in self.world.pop_events():
            if e["kind"] in ("rope_fault", "avatar_fault", "rope_snapped", "rope_released"):
                self.failed = f"{e['kind']}: {e.get('reason', '')}".strip(": ")
                return self.failed
        if self.world.rope is None:
            self.failed = "no rope"
        return self.failed

    def points(self) -> np.ndarray:
        p = self.world.rope.points()
        return p[:, 0] + 1j * p[:, 1]

    def end(self) -> complex:
        b = self.world.avatar.body.position
        return complex(b.x, b.y)

    def energy(self) -> float:
        return self.world.energy()

    def energy_model(self) -> tuple:
        """(masses of points 1.., rest lengths of the segments, EA or inf) for position_energy."""
        rope = self.world.rope
        av = self.world.avatar.body.mass
        if rope.kind == "straight":
            n_seg = len(self.points()) - 1
            rest = np.full(n_seg, np.nan)
            rest[-1] = rope.rest_length - float(np.sum(np.abs(np.diff(self.points()[:-1]))))
            masses = np.concatenate((np.zeros(n_seg - 1), [av]))
            # the stretch spreads over the whole rope (StraightRope._span): as the moving segment's EA
            ea = float(self.world.params["rope.stiffness"]) * (rest[-1] / rope.rest_length)
            return masses, rest, ea
        rest = np.asarray(rope.rest, dtype=float)
        masses = np.concatenate((np.full(len(rest) - 1, rope.node_mass), [av]))
        ea = float(self.world.params["rope.stiffness"]) if rope.kind == "spring" else math.inf
        return masses, rest, ea

    @property
    def rest_length(self) -> float:
        return self.world.rope.rest_length


# --------------------------------------------------------------------------------------------
def chain_geometry(anchor: complex, end: complex, segments: int):
    """Straight chain from anchor to end: node positions (segments + 1,) and rest lengths."""
    z = anchor + (end - anchor) * np.arange(segments + 1) / segments
    rest = np.full(segments, abs(end - anchor) / segments)
    return z, rest


def _out_of(bounds, z: np.ndarray) -> bool:
    x0, y0, x1, y1 = bounds
    return bool(np.any(z.real < x0) or np.any(z.real > x1) or np.any(z.imag < y0) or np.any(z.imag > y1))


class _ChainSim:
    """Shared bookkeeping of the chain baselines (node 0 is the fixed anchor)."""

    def __init__(self, z0, rest, node_mass, end_mass, stiffness, damping, rate, substeps,
                 iterations, gravity, end_fixed, bounds, v0=None):
        self.z0 = np.asarray(z0, dtype=complex)
        self.rest = np.asarray(rest, dtype=float)
        self.n = len(self.rest)
        self.masses = np.concatenate((np.full(self.n - 1, float(node_mass)), [float(end_mass)]))
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.rate, self.substeps, self.iterations = int(rate), int(substeps), int(iterations)
        self.dt = 1.0 / self.rate
        self.h = self.dt / self.substeps
        self.g = float(gravity)
        self.end_fixed = end_fixed
        self.bounds = bounds
        self.failed: str | None = None
        self.v0 = np.zeros(self.n, dtype=complex) if v0 is None else np.asarray(v0, dtype=complex)

    def check(self) -> str | None:
        if self.failed:
            return self.failed
        z = self.points()
        if not np.all(np.isfinite(z)):
            self.failed = "non-finite state"
        elif _out_of(self.bounds, z):
            self.failed = "a body left the level"
        elif np.max(np.abs(self.velocities())) > 1e3:
            self.failed = "speed above 1000 m/s"
        return self.failed

    def end(self) -> complex:
        return self.points()[-1]

    @property
    def rest_length(self) -> float:
        return float(self.rest.sum())

    def energy_model(self) -> tuple:
        """(masses of points 1.., rest lengths, EA or inf) for position_energy; a fixed end weighs 0."""
        m = self.masses.copy()
        if self.end_fixed:
            m[-1] = 0.0
        return m, self.rest, self.stiffness if self.elastic else math.inf

    def energy(self) -> float:
        z, v = self.points()[1:], self.velocities()
        m = self.masses
        if self.end_fixed:
            z, v, m = z[:-1], v[:-1], m[:-1]
        e = float(np.sum(0.5 * m * np.abs(v) ** 2 + m * self.g * z.imag))
        if self.elastic:
            stretch = np.abs(np.diff(self.points())) - self.rest
            e += 0.5 * float(np.sum(self.stiffness / self.rest * stretch ** 2))
        return e


class PymunkChain(_ChainSim):
    """A chain of pymunk point masses joined by PinJoints or DampedSprings (no shapes)."""

    def __init__(self, z0, rest, node_mass, end_mass, joint="pin", stiffness=2e4, damping=0.0,
                 rate=60, substeps=1, iterations=10, gravity=G, end_fixed=False,
                 bounds=(-1e9, -1e9, 1e9, 1e9), v0=None):
        super().__init__(z0, rest, node_mass, end_mass, stiffness, damping, rate, substeps,
                         iterations, gravity, end_fixed, bounds, v0)
        self.elastic = joint == "spring"
        s = pymunk.Space()
        s.gravity = (0.0, -self.g)
        s.iterations = self.iterations
        self.space = s
        prev = s.static_body
        prev_local = (self.z0[0].real, self.z0[0].imag)
        self.bodies = []
        for i in range(1, self.n + 1):
            if i == self.n and end_fixed:
                body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            else:
                body = pymunk.Body(float(self.masses[i - 1]), float("inf"))
            body.position = (self.z0[i].real, self.z0[i].imag)
            body.velocity = (self.v0[i - 1].real, self.v0[i - 1].imag)
            s.add(body)
            rest_i = float(self.rest[i - 1])
            if joint == "pin":
                c = pymunk.PinJoint(prev, body, prev_local, (0, 0))
                c.distance = rest_i
            else:
                c = pymunk.DampedSpring(prev, body, prev_local, (0, 0), rest_i, self.stiffness / rest_i,
                                        self.damping / rest_i)
            s.add(c)
            self.bodies.append(body)
            prev, prev_local = body, (0, 0)
        s.sleep_time_threshold = float("inf")

    def step(self, hook=None) -> None:
        h, s = self.h, self.space
        if hook is None:
            for _ in range(self.substeps):
                s.step(h)
            return
        hook(0, 0.0)
        for k in range(self.substeps):
            s.step(h)
            hook(k + 1, h)

    def points(self) -> np.ndarray:
        return np.array([self.z0[0]] + [complex(b.position.x, b.position.y) for b in self.bodies])

    def velocities(self) -> np.ndarray:
        return np.array([complex(b.velocity.x, b.velocity.y) for b in self.bodies])


class Box2DChain(_ChainSim):
    """A chain of Box2D 2.3 point masses (fixed rotation, no fixtures) joined by distance joints."""

    def __init__(self, z0, rest, node_mass, end_mass, soft=False, stiffness=2e4, damping=0.0,
                 rate=60, substeps=1, iterations=8, position_iterations=3, gravity=G,
                 end_fixed=False, bounds=(-1e9, -1e9, 1e9, 1e9), v0=None):
        super().__init__(z0, rest, node_mass, end_mass, stiffness, damping, rate, substeps,
                         iterations, gravity, end_fixed, bounds, v0)
        from Box2D import b2MassData, b2World

        self.elastic = soft
        self.position_iterations = int(position_iterations)
        w = b2World(gravity=(0.0, -self.g), doSleep=False)
        self.b2 = w
        prev = w.CreateStaticBody(position=(self.z0[0].real, self.z0[0].imag))
        w_prev = 0.0
        self.bodies = []
        for i in range(1, self.n + 1):
            p = (self.z0[i].real, self.z0[i].imag)
            if i == self.n and end_fixed:
                body = w.CreateStaticBody(position=p)
                wi = 0.0
            else:
                body = w.CreateDynamicBody(position=p, fixedRotation=True, bullet=False)
                md = b2MassData()
                md.mass, md.center, md.I = float(self.masses[i - 1]), (0.0, 0.0), 0.0
                body.massData = md
                body.linearVelocity = (self.v0[i - 1].real, self.v0[i - 1].imag)
                wi = 1.0 / float(self.masses[i - 1])
            rest_i = float(self.rest[i - 1])
            freq, ratio = 0.0, 0.0
            if soft:
                m_eff = 1.0 / (w_prev + wi)
                k, b = self.stiffness / rest_i, self.damping / rest_i
                omega = math.sqrt(k / m_eff)
                freq, ratio = omega / (2 * math.pi), b / (2 * m_eff * omega)
            j = w.CreateDistanceJoint(bodyA=prev, bodyB=body, anchorA=prev.position, anchorB=body.position,
                                      frequencyHz=freq, dampingRatio=ratio, collideConnected=False)
            j.length = rest_i
            self.bodies.append(body)
            prev, w_prev = body, wi

    def step(self, hook=None) -> None:
        h, w, vi, pi = self.h, self.b2, self.iterations, self.position_iterations
        if hook is None:
            for _ in range(self.substeps):
                w.Step(h, vi, pi)
            return
        hook(0, 0.0)
        for k in range(self.substeps):
            w.Step(h, vi, pi)
            hook(k + 1, h)

    def points(self) -> np.ndarray:
        return np.array([self.z0[0]] + [complex(b.position[0], b.position[1]) for b in self.bodies])

    def velocities(self) -> np.ndarray:
        return np.array([complex(b.linearVelocity[0], b.linearVelocity[1]) for b in self.bodies])


# --------------------------------------------------------------------------------------------
def _cross(a: complex, b: complex) -> float:
    return a.real * b.imag - a.imag * b.real


class SeedStraight:
    """The seed's straight rope: one explicit spring to the avatar, per-frame wrap and unwrap."""

    PIVOT_EPS = 1e-3

    def __init__(self, level, anchor, start, length, avatar_mass=5.0, stiffness=1e8, damping=0.0,
                 rate=60, substeps=1, iterations=10, gravity=G, bounds=(-1e9, -1e9, 1e9, 1e9)):
        self.rate, self.substeps = int(rate), int(substeps)
        self.dt = 1.0 / self.rate
        self.h = self.dt / self.substeps
        self.g = float(gravity)
        self.EA, self.damping = float(stiffness), float(damping)
        self.bounds = bounds
        self.failed = None
        self.mass = float(avatar_mass)
        s = pymunk.Space()
        s.gravity = (0.0, -self.g)
        s.iterations = int(iterations)
        s.sleep_time_threshold = float("inf")
        self.space = s
        self.filter = pymunk.ShapeFilter(categories=1)
        for b in level.tile_blocks():  # the seed made one static body per tile
            sh = pymunk.Poly(s.static_body, [(b.x0, b.y0), (b.x1, b.y0), (b.x1, b.y1), (b.x0, b.y1)])
            sh.filter = self.filter
            s.add(sh)
        self.corners = [complex(x, y) for x, y in level.corners()]
        self.body = pymunk.Body(self.mass, float("inf"))
        self.body.position = tuple(map(float, start))
        s.add(self.body)
        self.anchor = complex(*anchor)
        self.pivots: list[complex] = []
        self.total = float(length)
        self.spring = None
        self._set_spring()
        self._prev = self.end()
        self.wraps = self.unwraps = 0

    def _last(self) -> complex:
        return self.pivots[-1] if self.pivots else self.anchor

    def _fixed_length(self) -> float:
        pts = [self.anchor] + self.pivots
        return float(sum(abs(b - a) for a, b in zip(pts[:-1], pts[1:])))

    def _set_spring(self) -> None:
        if self.spring is not None:
            self.space.remove(self.spring)
        p = self._last()
        rest = max(self.total - self._fixed_length(), 1e-3)
        self.spring = pymunk.DampedSpring(self.space.static_body, self.body, (p.real, p.imag), (0, 0),
                                          rest, self.EA / rest, self.damping / rest)
        self.space.add(self.spring)

    def _blocked(self, a: complex, b: complex) -> bool:
        # Shrink the segment a little at both ends: pivots sit a hair outside their corners.
        d = b - a
        if abs(d) < 1e-6:
            return False
        u = d / abs(d)
        a2, b2 = a + 2 * self.PIVOT_EPS * u, b - 2 * self.PIVOT_EPS * u
        return self.space.segment_query_first((a2.real, a2.imag), (b2.real, b2.imag), 0.0,
                                              pymunk.ShapeFilter()) is not None

    def _outward(self, c: complex) -> complex:
        out = 0j
        for dx, dy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            q = c + 0.01 * complex(dx, dy)
            hit = self.space.point_query_nearest((q.real, q.imag), 0.0, pymunk.ShapeFilter())
            if hit is not None and hit.distance <= 0:
                out -= complex(dx, dy)
        return out / abs(out) if abs(out) > 0 else 0j

    def step(self, hook=None) -> None:
        if hook is not None:
            hook(0, 0.0)
        for k in range(self.substeps):
            self.space.step(self.h)
            if hook is not None:
                hook(k + 1, self.h)
        a1 = self.end()
        p = self._last()
        # Wrap: the moving segment crosses a block -> a pivot at the first corner swept.
        for _ in range(8):
            if not self._blocked(p, a1):
                break
            a0 = self._prev
            d0, d1 = a0 - p, a1 - p
            s = 1.0 if _cross(d0, d1) > 0 else -1.0
            best, best_ang = None, math.inf
            for c in self.corners:  # the seed scanned every block
                r = c - p
                if abs(r) < 3 * self.PIVOT_EPS or abs(r) > abs(d1) + 1e-9:
                    continue
                if s * _cross(d0, r) >= 0 and s * _cross(r, d1) >= 0:
                    ang = math.atan2(abs(_cross(d0, r)), (d0.conjugate() * r).real)
                    if ang < best_ang:
                        best, best_ang = c, ang
            if best is None:
                break
            q = best + self.PIVOT_EPS * self._outward(best)
            self.pivots.append(q)
            self.wraps += 1
            p = q
            self._set_spring()
        # Unwrap: the line from the avatar to the point before the last pivot is clear.
        while self.pivots:
            prev = self.pivots[-2] if len(self.pivots) > 1 else self.anchor
            if self._blocked(prev, a1):
                break
            self.pivots.pop()
            self.unwraps += 1
            self._set_spring()
        self._prev = a1

    def check(self) -> str | None:
        if self.failed:
            return self.failed
        z = self.end()
        v = self.body.velocity
        if not (math.isfinite(z.real) and math.isfinite(z.imag)):
            self.failed = "non-finite state"
        elif _out_of(self.bounds, np.array([z])):
            self.failed = "a body left the level"
        elif math.hypot(v.x, v.y) > 1e3:
            self.failed = "speed above 1000 m/s"
        return self.failed

    def end(self) -> complex:
        p = self.body.position
        return complex(p.x, p.y)

    def points(self) -> np.ndarray:
        return np.array([self.anchor] + self.pivots + [self.end()])

    @property
    def rest_length(self) -> float:
        return self.total

    def energy_model(self) -> tuple:
        pts = self.points()
        rest = np.full(len(pts) - 1, np.nan)
        rest[-1] = self.spring.rest_length
        masses = np.concatenate((np.zeros(len(pts) - 2), [self.mass]))
        return masses, rest, self.EA

    def energy(self) -> float:
        v, z = self.body.velocity, self.end()
        e = 0.5 * self.mass * (v.x ** 2 + v.y ** 2) + self.mass * self.g * z.imag
        rest = self.spring.rest_length
        stretch = abs(z - self._last()) - rest
        return e + 0.5 * self.EA / rest * stretch ** 2


# --------------------------------------------------------------------------------------------
BASELINES = {
    # model -> the baselines compared with it; the first is the seed-faithful one
    "spring": ("explicit", "pymunk-spring", "box2d-soft"),
    "rigid": ("pymunk-pin", "box2d"),
    "straight": ("seed-straight", "pymunk-pin", "box2d"),
}
SEED_FAITHFUL = {"spring": "explicit", "rigid": "pymunk-pin", "straight": "seed-straight"}


def make_chain(engine: str, z0, rest, node_mass, end_mass, settings: Mapping[str, Any], stiffness, damping,
               gravity=G, end_fixed=False, bounds=(-1e9, -1e9, 1e9, 1e9), v0=None):
    """A chain baseline by name with solver ``settings`` (rate, substeps, iterations)."""
    rate, sub, it = settings["rate"], settings["substeps"], settings["iterations"]
    common = dict(rate=rate, substeps=sub, iterations=it, gravity=gravity, end_fixed=end_fixed,
                  bounds=bounds, stiffness=stiffness, damping=damping, v0=v0)
    if engine == "pymunk-pin":
        return PymunkChain(z0, rest, node_mass, end_mass, joint="pin", **common)
    if engine == "pymunk-spring":
        return PymunkChain(z0, rest, node_mass, end_mass, joint="spring", **common)
    if engine == "box2d":
        return Box2DChain(z0, rest, node_mass, end_mass, soft=False, **common)
    if engine == "box2d-soft":
        return Box2DChain(z0, rest, node_mass, end_mass, soft=True, **common)
    raise KeyError(engine)
