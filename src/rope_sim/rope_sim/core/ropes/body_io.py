"""One pymunk body's position, velocity and mass as plain floats, through Chipmunk's accessors.

pymunk's ``Body.position`` and ``.velocity`` build a ``Vec2d`` on every read and pass every
write through Python properties; the straight rope reads and writes its avatar a few times a
substep, where that is a good part of its cost. These are the Chipmunk calls those properties
make (pymunk's cffi library), called directly: the same numbers, without the wrapping. The
argument is ``body._body``, the body's native handle (pymunk is pinned in requirements.txt;
body_mirror.py reads Chipmunk's body structs in place).

``get_position(h)`` / ``get_velocity(h)`` return a struct with ``.x`` and ``.y``;
``set_position(h, (x, y))`` / ``set_velocity(h, (x, y))`` write one.
"""
from __future__ import annotations

from pymunk._chipmunk_cffi import lib

get_position = lib.cpBodyGetPosition
get_velocity = lib.cpBodyGetVelocity
set_position = lib.cpBodySetPosition
set_velocity = lib.cpBodySetVelocity
get_mass = lib.cpBodyGetMass

__all__ = ["get_mass", "get_position", "get_velocity", "set_position", "set_velocity"]
