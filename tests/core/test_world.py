"""World behaviour: walking, jumping, firing in 8 directions, reeling, release, bad input (bad parameters:
test_param_validation.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rope_sim.core.level import Level
from rope_sim.core.world import World, WorldOptions

TILE = 0.5


def box_level(cols=40, rows=30, extra=(), spawn=(10.0, 1.0)):
    solid = np.zeros((rows, cols), dtype=bool)
    solid[0, :] = solid[-1, :] = True
    solid[:, 0] = solid[:, -1] = True
    for c0, r0, c1, r1 in extra:
        solid[r0:r1, c0:c1] = True
    return Level.from_grid(solid, TILE, spawn)


def settle(world, frames=30):
    world.step(frames)
    world.pop_events()


# --- walking and the tile seams ---------------------------------------------------------

def seam_level():
    """A 60 m floor whose tiles merge into many rectangles: columns of varying depth below
    one continuous walking surface, so any seam would lie right under the avatar's path."""
    cols, rows = 130, 12
    solid = np.zeros((rows, cols), dtype=bool)
    for c in range(cols):
        depth = 1 + (c * 7) % 4  # 1..4 tiles deep: a different rectangle every column or so
        solid[4 - depth + 1:5, c] = True
    solid[:, 0] = solid[:, -1] = True
    return Level.from_grid(solid, TILE, spawn=(1.5, 3.0))


@pytest.mark.parametrize("merge", [True, False])
def test_walking_across_tile_seams_stays_level(merge):
    level = seam_level()
    world = World(level, options=WorldOptions(merge_tiles=merge))
    settle(world, 60)
    y0 = world.avatar.body.position.y
    world.set_input(1, 0)
    vy, ys = [], []
    for _ in range(int(10 * 60)):
        world.step()
        vy.append(world.avatar.body.velocity.y)
        ys.append(world.avatar.body.position.y)
        assert world.avatar.on_ground
    assert world.avatar.body.position.x > 45.0  # it walked most of the floor
    assert max(map(abs, vy)) < 0.02, "the avatar bumped at a seam"
    assert max(abs(y - y0) for y in ys) < 2e-3


def test_merged_level_has_one_rectangle_under_the_walkway():
    level = seam_level()
    top = [b for b in level.blocks if abs(b.y1 - 2.5) < 1e-9]
    # one rectangle spans the whole surface the avatar walks on
    assert any(b.x0 <= 0.5 and b.x1 >= 64.5 for b in top)


def test_walk_speed_and_facing():
    world = World(box_level())
    settle(world)
    world.set_input(-1, 0)
    world.step(60)
    s = world.avatar.state()
    assert s.vx == pytest.approx(-world.params["avatar.move_speed"])
    assert s.facing == -1
    world.set_input(0, 0)
    world.step(30)
    s = world.avatar.state()
    assert s.vx == pytest.approx(0.0, abs=1e-9)
    assert s.facing == -1  # facing is the last horizontal direction moved


# --- jumping ------------------------------------------------------------------------------

def test_jump_only_from_ground_keeps_horizontal_velocity():
    world = World(box_level())
    settle(world)
    world.set_input(1, 0)
    world.step(30)
    vx = world.avatar.body.velocity.x
    world.set_input(1, 0, jump=True)
    world.step()
    s = world.avatar.state()
    assert not s.on_ground
    assert s.vy == pytest.approx(world.params["avatar.jump_speed"] - 9.81 / 60, rel=1e-6)
    assert s.vx == pytest.approx(vx)
    # a held jump in the air does nothing
    world.step(5)
    vy_before = world.avatar.body.velocity.y
    world.step()
    assert world.avatar.body.velocity.y < vy_before
    # with no arrow held the horizontal velocity is kept in the air (Newton's first law)
    world.set_input(0, 0)
    vx_air = world.avatar.body.velocity.x
    world.step(10)
    assert not world.avatar.on_ground
    assert world.avatar.body.velocity.x == pytest.approx(vx_air)
    world.step(120)
    assert world.avatar.on_ground


def test_jump_height_follows_jump_speed():
    world = World(box_level(), {"avatar.jump_speed": 6.0})
    settle(world)
    y0 = world.avatar.body.position.y
    world.set_input(0, 0, jump=True)
    world.step()
    world.set_input(0, 0)
    top = y0
    for _ in range(120):
        world.step()
        top = max(top, world.avatar.body.position.y)
    assert top - y0 == pytest.approx(6.0 ** 2 / (2 * 9.81), rel=0.03)


def test_air_steering():
    world = World(box_level(), avatar_start=(10.0, 10.0))
    world.set_input(1, 0)
    world.step(20)
    assert not world.avatar.on_ground
    assert 0.0 < world.avatar.body.velocity.x <= world.params["avatar.move_speed"] + 1e-9


# --- firing ---------------------------------------------------------------------------------

def ray_box(origin, d, block):
    """Independent slab-method ray/box intersection; returns the distance or None."""
    t0, t1 = -math.inf, math.inf
    for o, v, lo, hi in ((origin[0], d[0], block.x0, block.x1), (origin[1], d[1], block.y0, block.y1)):
        if abs(v) < 1e-12:
            if not lo <= o <= hi:
                return None
            continue
        a, b = (lo - o) / v, (hi - o) / v
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t1 < max(t0, 0.0):
        return None
    return t0 if t0 >= 0 else None


DIRECTIONS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]


@pytest.mark.parametrize("move", DIRECTIONS)
def test_fire_in_eight_directions_hits_the_first_block(move):
    # blocks at known places around the avatar, some shadowing others
    level = box_level(extra=[(26, 10, 28, 14), (32, 6, 34, 20), (14, 16, 22, 17), (4, 18, 6, 19),
                             (5, 4, 8, 6), (25, 3, 27, 4)], spawn=(10.0, 6.0))
    world = World(level, {"gravity": 0.0, "rope.max_length": 30.0}, avatar_start=(10.0, 6.0))
    world.set_input(*move)
    res = world.fire()
    origin = (10.0, 6.0)
    d = np.array(move, dtype=float) / np.hypot(*move)
    hits = [t for b in level.blocks if (t := ray_box(origin, d, b)) is not None]
    expected = min(hits)
    assert res.ok, res.reason
    assert res.direction == pytest.approx(tuple(d))
    assert res.length == pytest.approx(expected, abs=1e-6)
    assert res.anchor == pytest.approx((origin[0] + d[0] * expected, origin[1] + d[1] * expected), abs=1e-6)
    kinds = [e["kind"] for e in world.pop_events()]
    assert kinds == ["rope_attached"]


def test_fire_uses_facing_without_arrows():
    world = World(box_level(), {"gravity": 0.0}, avatar_start=(10.0, 6.0))
    world.set_input(-1, 0)
    world.step()
    world.set_input(0, 0)
    res = world.fire()
    assert res.ok and res.direction == (-1.0, 0.0)
    assert res.anchor[0] == pytest.approx(TILE)


def test_fire_rejections_name_the_reason_and_change_nothing():
    world = World(box_level(extra=[(20, 13, 24, 14)]), {"gravity": 0.0, "rope.min_length": 2.0,
                                                      "rope.max_length": 5.0}, avatar_start=(11.0, 6.0))
    before = world.counts()
    world.set_input(1, 0)
    res = world.fire()  # wall at x = 19.5: 8.5 m away
    assert not res.ok and res.reason.startswith("too far")
    world.set_input(-1, 0)
    far = world.fire()  # wall at x = 0.5: 10.5 m
    assert not far.ok and "too far" in far.reason
    world2 = World(box_level(), {"gravity": 0.0, "rope.min_length": 2.0}, avatar_start=(1.5, 6.0))
    world2.set_input(-1, 0)
    near = world2.fire()
    assert not near.ok and near.reason.startswith("too near")
    assert world.rope is None and world.counts() == before
    kinds = [e["kind"] for e in world.pop_events()]
    assert kinds == ["rope_rejected", "rope_rejected"]


def test_fire_with_nothing_to_hit():
    solid = np.zeros((10, 10), dtype=bool)
    solid[0, :] = True  # only a floor
    world = World(Level.from_grid(solid, TILE, (2.5, 1.0)), {"gravity": 0.0})
    world.set_input(0, 1)
    res = world.fire()
    assert not res.ok and res.reason == "nothing hit"
    assert res.message() == "rejected: nothing hit"


def _owned(world) -> dict:
    """The space's counts, with the shapes a chain's gate holds out of the space (shape_gate.py)."""
    c = world.counts()
    rope = world.rope
    if rope is not None and hasattr(rope, "gate"):
        c["shapes"] += len(rope.shapes) - rope.gate.count_in()
    return c


def test_fire_replaces_the_rope_and_release_restores_counts():
    world = World(box_level(), avatar_start=(10.0, 6.0))
    baseline = world.counts()
    world.set_input(0, 1)
    assert world.fire().ok
    world.set_input(0, 0)  # holding up would reel out
    with_rope = world.counts()
    world.step(30)
    world.set_input(0, 1)
    assert world.fire().ok  # replace
    world.set_input(0, 0)
    world.step(30)
    assert _owned(world) == with_rope
    assert world.release()
    assert world.counts() == baseline
    assert not world.release()
    kinds = [e["kind"] for e in world.pop_events()]
    assert kinds == ["rope_attached", "rope_released", "rope_attached", "rope_released"]


# --- reeling and release ---------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_reel_clamps_to_min_and_max(kind):
    world = World(box_level(), {"rope.type": kind, "rope.min_length": 2.0, "rope.max_length": 9.0,
                                "rope.reel_speed": 4.0}, avatar_start=(10.0, 8.0))
    world.set_input(0, 1)
    assert world.fire().ok  # ceiling at y = 14.5: 6.5 m
    world.set_input(0, -1)  # down shortens
    speeds = []
    for _ in range(120):
        world.step()
        speeds.append(abs(world.avatar.body.velocity.y))
    assert world.rope.rest_length == pytest.approx(2.0)
    assert max(speeds) < 4.0 * 1.5  # no jolt: the avatar moves at about the reel speed
    world.set_input(0, 1)  # up lengthens
    world.step(240)
    assert world.rope.rest_length == pytest.approx(9.0)
    assert world.rope.length == pytest.approx(9.0, rel=0.02)
    assert np.all(np.isfinite(world.rope.points()))


@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_release_keeps_momentum(kind):
    world = World(box_level(), {"rope.type": kind}, avatar_start=(14.0, 10.0))
    assert world.attach((10.0, 14.5)).ok
    world.step(40)
    v = world.avatar.body.velocity
    world.release()
    assert world.avatar.body.velocity == v
    world.step()
    assert world.avatar.body.velocity.x == pytest.approx(v.x)


def test_swinging_with_the_arrows_pumps_the_swing():
    def amplitude(push):
        world = World(box_level(), avatar_start=(10.0, 8.5))
        assert world.attach((10.0, 14.5)).ok
        xs = []
        for k in range(600):
            vx = world.avatar.body.velocity.x
            world.set_input((1 if vx >= 0 else -1) if push else 0, 0)
            world.step()
            xs.append(world.avatar.body.position.x)
        return max(xs) - min(xs)

    assert amplitude(False) < 0.01
    assert amplitude(True) > 2.0


# --- input validation ------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [(float("nan"), 0), (0, float("inf")), (1e9, 0), ("x", 0)])
def test_garbage_input_is_ignored(bad):
    world = World(box_level())
    world.set_input(1, 0)
    assert world.set_input(*bad) is not None
    assert world.move == (1.0, 0.0)


def test_inputs_beyond_one_are_clamped():
    world = World(box_level())
    assert world.set_input(5, -3) is None
    assert world.move == (1.0, -1.0)


def test_reset_respawns_and_removes_the_rope():
    world = World(box_level(), avatar_start=(10.0, 6.0))
    baseline = world.counts()
    world.set_input(0, 1)
    world.fire()
    world.step(30)
    world.reset()
    assert world.rope is None and world.counts() == baseline
    assert tuple(world.avatar.body.position) == (10.0, 6.0)


def test_resting_avatar_sleeps_without_rope():
    world = World(box_level())
    world.step(120)
    assert world.avatar.body.is_sleeping
    world.set_input(1, 0)
    world.step()
    assert not world.avatar.body.is_sleeping


@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_reeling_in_under_a_block_never_pulls_the_avatar_into_it(kind):
    # a thin slab (y 14.5 .. 15) with the anchor on its underside; reel in far past the point
    # where the avatar meets the slab: the avatar stops against it, the winch stalls
    level = box_level(extra=[(14, 29 - 1, 26, 29)], spawn=(10.0, 1.0))
    slab = [b for b in level.blocks if b.x0 == 7.0][0]
    world = World(level, {"rope.type": kind, "rope.min_length": 0.1, "rope.reel_speed": 4.0},
                  avatar_start=(10.0, 8.0))
    assert world.attach((10.0, slab.y0)).ok
    world.set_input(0, -1)
    half = world.avatar.size / 2
    top = -math.inf
    for _ in range(300):
        world.step()
        top = max(top, world.avatar.body.position.y + half)
    assert top <= slab.y0 + 0.01
    # the winch slipped instead of winding up tension: once the button is let go, the rope
    # holds the avatar at the slab with a tension below the slip limit (20 avatar weights)
    world.set_input(0, 0)
    world.step(30)
    assert world.rope is not None
    assert world.rope.tension <= 20 * world.avatar.mass * 9.81
    assert world.rope.rest_length >= math.dist(world.rope.points()[0], world.rope.points()[-1]) - 0.05
