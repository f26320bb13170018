"""A rope at rest costs little: its repeated substep is reused and repeating frames are skipped,
with the same result as stepping them."""
from __future__ import annotations

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.core.ropes import rest

G = 9.80665


def _hang(kind, frames, memo=True, monkeypatch=None, skip=True):
    if not memo:
        monkeypatch.setattr(rest.RestMemo, "recall", lambda self, key, x, v: self.clear())
    world = scenes.hanging(kind)
    world.options.skip_rest = skip
    tension = []
    for _ in range(frames):
        world.step()
        tension.append(world.rope.tension)
    return world, np.array(tension)


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_a_resting_rope_skips_its_frames_and_still_holds_the_weight(kind, monkeypatch):
    world, tension = _hang(kind, 900)
    assert world.rest_frames > 500  # it came to rest and stayed there
    full, full_tension = _hang(kind, 900, memo=False, monkeypatch=monkeypatch)
    assert full.rest_frames == 0
    weight = 5.0 * G
    # the weight held as by solving every substep, to the settling projection's accuracy
    assert np.abs(tension - full_tension).max() < 1e-4 * weight
    assert abs(tension[-120:].mean() / weight - 1.0) < 1e-3
    assert np.abs(world.rope.points() - full.rope.points()).max() < 1e-6


def test_skipped_frames_are_the_frames_stepping_would_give():
    skipped, _ = _hang("spring", 700)
    stepped, _ = _hang("spring", 700, skip=False)
    assert skipped.rest_frames > 300 and stepped.rest_frames == 0
    np.testing.assert_array_equal(skipped.rope.points(), stepped.rope.points())
    assert skipped.t == stepped.t and skipped.steps == stepped.steps
    # anything that changes the frame wakes it, with the same result as never having skipped
    for world in (skipped, stepped):
        world.set_input(1.0, 0.0)
        world.step(20)
        world.set_input(0.0, 0.0)
        world.set_params({"rope.damping": 50.0})
        world.step(20)
        body = world.avatar.body
        body.velocity = (body.velocity.x + 0.2, body.velocity.y)  # a body moved from outside
        world.step(20)
    np.testing.assert_array_equal(skipped.rope.points(), stepped.rope.points())
    assert skipped.rope.tension == stepped.rope.tension


def test_level_objects_keep_the_frames_stepping(monkeypatch):
    # objects move on their own (platforms, conveyors): a frame never repeats for sure
    world = scenes.hanging("rigid")
    monkeypatch.setattr(world, "objects", object())
    assert not world._frame_repeats(world.rope, 2)


def _standing(skip: bool):
    from rope_sim.core.level import load_level
    from rope_sim.core.world import World
    from rope_sim.paths import find_level

    world = World(load_level(find_level("default")))
    world.options.skip_rest = skip
    return world


def _avatar(world):
    b = world.avatar.body
    return (b.position.x, b.position.y, b.velocity.x, b.velocity.y, world.avatar.on_ground, world.t, world.steps)


def test_a_sleeping_avatar_without_a_rope_skips_its_frames_with_the_stepped_result():
    skipped, stepped = _standing(True), _standing(False)
    for world in (skipped, stepped):
        world.step(120)  # it lands, stands still and falls asleep (pymunk's 0.5 s)
    assert skipped.avatar.body.is_sleeping and stepped.avatar.body.is_sleeping
    assert skipped.rest_frames > 60 and stepped.rest_frames == 0
    assert _avatar(skipped) == _avatar(stepped)
    # walking, jumping and a fired rope wake it, with the same result as never having skipped
    for world in (skipped, stepped):
        world.set_input(1.0, 0.0)
        world.step(30)
        world.set_input(0.0, 0.0)
        world.step(90)
        world.set_input(0.0, 0.0, jump=True)
        world.step(1)
        world.set_input(0.0, 0.0)
        world.step(120)
    assert _avatar(skipped) == _avatar(stepped)
    frames = skipped.rest_frames
    skipped.avatar.body.velocity = (0.5, 0.0)  # a body moved from outside wakes the frame too
    skipped.step()
    assert skipped.rest_frames == frames


def test_an_awake_avatar_keeps_stepping():
    world = _standing(True)
    world.options.allow_sleep = False
    world._update_sleep()
    world.step(120)
    assert not world.avatar.body.is_sleeping and world.rest_frames == 0
