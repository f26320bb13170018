"""One pymunk space step without pymunk's Python bookkeeping, when there is none to do.

``pymunk.Space.step`` checks the bodies added since the last step, locks the space, calls
Chipmunk's ``cpSpaceStep``, then adds and removes what collision callbacks deferred and runs
their post-step callbacks. The World steps its space a few times a frame and usually has none of
that pending, and the wrapper costs about as much as stepping the avatar alone in C (about 0.9
against 1.1 µs measured on the straight pendulum's space). ``step_space`` makes the same
Chipmunk call with the space locked, as ``Space.step`` does, and leaves everything else to
``Space.step`` whenever anything is pending before the step; what a collision callback defers
during it is done after it, as ``Space.step`` does. pymunk is pinned in requirements.txt (its
private attributes are read here, as body_io.py calls its cffi library).
"""
from __future__ import annotations

import pymunk
from pymunk._chipmunk_cffi import lib

_STEP = lib.cpSpaceStep


def step_space(space: pymunk.Space, h: float) -> None:
    """``space.step(h)``, the same numbers, without its Python bookkeeping when none is pending."""
    if (space._bodies_to_check or space._add_later or space._remove_later or space._post_step_callbacks
            or space.threaded):
        space.step(h)
        return
    space._locked = True
    try:
        _STEP(space._space, h)
    finally:
        space._locked = False
    if space._removed_shapes:
        space._removed_shapes.clear()
    if space._add_later or space._remove_later or space._post_step_callbacks:
        _deferred(space)


def _deferred(space: pymunk.Space) -> None:
    """What Space.step does after Chipmunk's step: the adds, removals and post-step callbacks that
    collision callbacks deferred while the space was locked."""
    space.add(*space._add_later)
    space._add_later.clear()
    removed = set()
    while space._remove_later:
        to_remove, _ = space._remove_later.popitem()
        if to_remove not in removed:
            removed.add(to_remove)
            space._remove(to_remove)
    for key in space._post_step_callbacks:
        space._post_step_callbacks[key](space)
    space._post_step_callbacks.clear()
