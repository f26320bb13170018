"""Every shipped level loads and steps with every rope type (one parametrised test, as Gymnasium does)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rope_sim.core.level import load_level
from rope_sim.core.world import World

LEVELS = sorted((Path(__file__).resolve().parents[2] / "levels").glob("*.tmx"))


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


# What the hand-written TMX decoder (replaced by pytiled-parser in issue 15) loaded from every map
# in levels/ and tests/data/levels/, recorded with it at 82d9518 before it was removed.
ROOT = Path(__file__).resolve().parents[2]
EXPECTED = json.loads((ROOT / "tests" / "data" / "levels" / "expected_loads.json").read_text(encoding="utf-8"))


def snapshot(level) -> dict:
    """A level as JSON-ready data (tuples as lists), in the recording's shape."""
    return json.loads(json.dumps({
        "width": level.width, "height": level.height, "pixels_per_meter": level.pixels_per_meter,
        "tile_size": level.tile_size, "tile_count": level.tile_count,
        "blocks": [[b.x0, b.y0, b.x1, b.y1] for b in level.blocks],
        "spawn": list(level.spawn),
        "objects": [{"name": o.name, "type": o.type, "x": o.x, "y": o.y, "width": o.width, "height": o.height,
                     "properties": o.properties, "polyline": [list(p) for p in o.polyline], "shape": o.shape}
                    for o in level.objects],
    }))


def test_the_recording_covers_every_map():
    maps = sorted(str(p.relative_to(ROOT)) for p in [*(ROOT / "levels").glob("*.tmx"),
                                                      *(ROOT / "tests" / "data" / "levels").glob("*.tmx")])
    assert sorted(EXPECTED) == maps


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_map_loads_to_the_same_blocks_spawn_and_objects(name):
    # Exact equality, floats included: the same map must give the same world, bit for bit.
    assert snapshot(load_level(str(ROOT / name))) == EXPECTED[name]
