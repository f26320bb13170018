"""core/space_step.py: pymunk's step without its Python bookkeeping gives the same numbers, and
hands anything pending (bodies to check, deferred adds, post-step callbacks) to Space.step, and
does what a collision callback defers during the step after it, as Space.step does."""
from __future__ import annotations

import pymunk
import pytest

from rope_sim.core.space_step import step_space


def _space():
    space = pymunk.Space()
    space.gravity = (0.0, -9.81)
    floor = pymunk.Segment(space.static_body, (-10.0, 0.0), (10.0, 0.0), 0.05)
    floor.friction = 0.8
    box = pymunk.Body(2.0, pymunk.moment_for_box(2.0, (0.5, 0.5)))
    box.position = (0.3, 2.0)
    box.angular_velocity = 1.5
    shape = pymunk.Poly.create_box(box, (0.5, 0.5), 0.0)
    shape.friction = 0.8
    space.add(floor, box, shape)
    return space, box


def test_the_same_numbers_as_space_step():
    # a box falls, lands and tumbles on a floor: 240 substeps through contacts, bit for bit
    a, box_a = _space()
    b, box_b = _space()
    for _ in range(240):
        a.step(1 / 240)
        step_space(b, 1 / 240)
        assert tuple(box_a.position) == tuple(box_b.position)
        assert tuple(box_a.velocity) == tuple(box_b.velocity)
        assert box_a.angle == box_b.angle
    assert box_b.position.y < 1.0  # it fell and landed


def test_pending_work_is_left_to_space_step():
    space, box = _space()
    step_space(space, 1 / 240)
    called = []
    space.add_post_step_callback(lambda s, key: called.append(key), "k")
    step_space(space, 1 / 240)
    assert called == ["k"]  # the post-step callback ran, once
    step_space(space, 1 / 240)
    assert called == ["k"]
    bad = pymunk.Body(0.0, 1.0)  # a dynamic body without mass: Space.step's check refuses it
    space.add(bad, pymunk.Circle(bad, 0.1))
    with pytest.raises(AssertionError):
        step_space(space, 1 / 240)


def test_what_a_collision_callback_defers_is_done_after_the_step():
    # a callback that removes the box when it touches the floor and registers a post-step
    # callback: both wait for the step to end (the space is locked during it) and both happen
    # right after it, in the same call
    space, box = _space()
    shape = next(iter(box.shapes))
    shape.collision_type = 1
    step, began, seen = [0], [], []

    def begin(arbiter, s, data):
        began.append(step[0])
        s.remove(box, shape)  # (deferred: the space is locked)
        s.add_post_step_callback(lambda sp, key: seen.append((step[0], box in sp.bodies)), "after")

    space.on_collision(1, None, begin=begin)
    for k in range(480):
        step[0] = k
        step_space(space, 1 / 240)
        if began:
            break
    assert began and seen == [(began[0], False)]
    assert box not in space.bodies and shape not in space.shapes
