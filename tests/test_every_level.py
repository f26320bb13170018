"""Every shipped level loads and steps with every rope type (one parametrised test, as Gymnasium does)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rope_sim.core.level import load_level
from rope_sim.core.world import World

LEVELS = sorted((Path(__file__).resolve().parents[1] / "levels").glob("*.tmx"))


@pytest.mark.parametrize("path", LEVELS, ids=[p.name for p in LEVELS])
@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_level_steps_with_each_rope(path, kind):
    world = World(load_level(str(path)), {"rope.type": kind})
    world.step(30)
    fired = False
    for move in [(0, 1), (1, 1), (-1, 1), (1, 0), (-1, 0)]:
        world.set_input(*move)
        if world.fire().ok:
            fired = True
            break
    assert fired, "no direction reaches a block from the spawn"
    world.set_input(1, 0)
    world.step(120)
    assert all(np.isfinite([world.avatar.body.position.x, world.avatar.body.position.y]))
    world.set_input(0, 0)
    world.release()
    assert world.counts() == world.baseline_counts
