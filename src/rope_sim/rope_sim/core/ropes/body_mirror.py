"""The chain's state exchange with pymunk: the chosen bodies' positions and velocities, read and
written where Chipmunk keeps them.

The chain's points are pymunk bodies. Rather than ask pymunk for them (a call per body, or its
batch API's pass over every body of the space), a kernel reads and writes the fields of
Chipmunk's own ``cpBody`` structs through one numpy view over the memory that holds them:
positions, velocities and the transform Chipmunk derives its positions from, so the substep
calls nothing in pymunk and touches no other body. The offsets are Chipmunk 7's (pymunk is pinned
in requirements.txt); ``check_layout`` proves them against pymunk's own accessors when this
module loads, and refuses a pymunk whose bodies are laid out otherwise.

Writing a position in place is what ``cpBodySetPosition`` does for a body whose centre of gravity
is its origin (every body a mirror takes), less the wake-up of the bodies it touches: nothing
sleeps while a rope exists (World._update_sleep), and a chain wakes the space once, with
``wake_all``, at its first substep.
"""
from __future__ import annotations

import numpy as np
import pymunk
from pymunk._chipmunk import ffi, lib

from ..jit import kernel

# cpBody's fields, in float64 words from its start (chipmunk_structs.h: two function pointers, m,
# m_inv, i, i_inv, cog, p, v, f, a, w, t, then the transform a, b, c, d, tx, ty)
COG_X, COG_Y = 6, 7
P_X, P_Y = 8, 9
V_X, V_Y = 10, 11
T_X, T_Y = 21, 22  # the transform's translation: what cpBodyGetPosition returns
WORDS = 23  # the words of each body a mirror reads or writes (up to the transform's)


def _words(body: pymunk.Body) -> np.ndarray:
    """A float64 view of the first WORDS words of ``body``'s cpBody."""
    return np.frombuffer(ffi.buffer(ffi.cast("char *", body._body), 8 * WORDS), dtype=np.float64)


def check_layout() -> None:
    """Raise ImportError unless a body's fields sit where this module reads and writes them: what
    pymunk's setters store is found there (an offset centre of gravity tells the position from the
    transform's translation), and Chipmunk steps on from what is written there."""
    body = pymunk.Body(2.5, float("inf"))
    body.center_of_gravity = (0.125, -0.25)
    body.position, body.velocity = (0.375, -1.25), (3.5, -0.625)
    w = _words(body)
    stored = (w[COG_X], w[COG_Y], w[P_X], w[P_Y], w[T_X], w[T_Y], w[V_X], w[V_Y])
    space = pymunk.Space()  # (no gravity, no damping: a step moves a body by v·dt)
    moved = pymunk.Body(2.5, float("inf"))
    space.add(moved)
    w = _words(moved)
    w[P_X], w[P_Y], w[T_X], w[T_Y], w[V_X], w[V_Y] = 7.25, -8.5, 7.25, -8.5, -9.75, 10.125
    v = lib.cpBodyGetVelocity(moved._body)
    space.step(0.5)
    p = lib.cpBodyGetPosition(moved._body)
    if (stored != (0.125, -0.25, 0.5, -1.5, 0.375, -1.25, 3.5, -0.625)
            or (v.x, v.y, p.x, p.y) != (-9.75, 10.125, 7.25 - 9.75 * 0.5, -8.5 + 10.125 * 0.5)):
        raise ImportError(f"pymunk {pymunk.version}: its bodies are not laid out as Chipmunk 7's cpBody, which the "
                          "chain ropes read in place (body_mirror.py); install the pymunk of requirements.txt")


check_layout()


class BodyMirror:
    """Reads and writes chosen bodies' positions and velocities in place, in one kernel call.

    The state is kept as complex numbers x + iy, positions and velocities. A leading point that
    is not a pymunk body (the rope's anchor) is passed in and out alongside.

    ``memory`` is a float64 view spanning the chosen bodies' structs and ``slots`` the word at
    which each one starts (the anchor's entry first, unused); the mirror keeps the bodies alive, so
    the view never outlives them.
    """

    def __init__(self) -> None:
        self._bodies: list[pymunk.Body] = []
        self.memory = np.zeros(0)
        self.slots = np.zeros(1, dtype=np.int64)

    def choose(self, bodies: list[pymunk.Body]) -> None:
        addresses = [int(ffi.cast("uintptr_t", b._body)) for b in bodies]
        if any(a % 8 for a in addresses):  # (malloc's alignment: the slots count float64 words)
            raise ValueError("BodyMirror: a body's struct is not aligned to 8 bytes")
        for b in bodies:
            w = _words(b)
            if w[COG_X] != 0.0 or w[COG_Y] != 0.0:
                raise ValueError("BodyMirror: a body's centre of gravity is not at its origin")
        base = min(addresses)
        span = max(addresses) - base + 8 * WORDS
        self.memory = np.frombuffer(ffi.buffer(ffi.cast("char *", base), span), dtype=np.float64)
        self.slots = np.array([-1] + [(a - base) // 8 for a in addresses], dtype=np.int64)
        self._bodies = list(bodies)

    def read(self, anchor_z: complex, anchor_v: complex) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities, as complex arrays x + iy: the anchor, then the chosen bodies."""
        m = self.slots.shape[0]
        x, v = np.empty(m, dtype=np.complex128), np.empty(m, dtype=np.complex128)
        gather(self.memory, self.slots, anchor_z, anchor_v, x, v)
        return x, v

    def write(self, z: np.ndarray, v: np.ndarray) -> None:
        """Write back the bodies' positions and velocities of ``z``, ``v`` (as read: the anchor
        first, not written)."""
        scatter(self.memory, self.slots, z, v)


def wake_all(space: pymunk.Space) -> None:
    """Wake every body of ``space`` and restart its idle time (``cpBodyActivate``, which writing a
    body through pymunk runs for it and what it touches)."""
    for body in space.bodies:
        body.activate()


def space_gravity(space: pymunk.Space) -> tuple[float, float]:
    """The space's gravity, through Chipmunk's accessor (``Space.gravity`` builds a Vec2d each read)."""
    g = lib.cpSpaceGetGravity(space._space)
    return g.x, g.y


@kernel
def gather(memory, slots, anchor_z, anchor_v, x, v):
    """The anchor's ``anchor_z``, ``anchor_v`` into ``x[0]``, ``v[0]`` and the position (as
    cpBodyGetPosition: the transform's translation) and velocity of the body at each of ``slots[1:]``
    into the rest (filled in place: a returned array costs numba more to hand back than the copy)."""
    x[0], v[0] = anchor_z, anchor_v
    for k in range(1, slots.shape[0]):
        s = slots[k]
        x[k] = complex(memory[s + T_X], memory[s + T_Y])
        v[k] = complex(memory[s + V_X], memory[s + V_Y])


@kernel
def scatter(memory, slots, z, v):
    """Write complex positions and velocities ``z[1:]``, ``v[1:]`` into the bodies at ``slots[1:]``:
    the position and the transform's translation (cpBodySetPosition's, with the centre of gravity at
    the origin) and the velocity."""
    for k in range(1, slots.shape[0]):
        s = slots[k]
        px, py = z[k].real, z[k].imag
        memory[s + P_X], memory[s + P_Y] = px, py
        memory[s + T_X], memory[s + T_Y] = px, py
        memory[s + V_X], memory[s + V_Y] = v[k].real, v[k].imag
