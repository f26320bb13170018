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
