"""The chain's shape gate (core/ropes/shape_gate.py): the points far from every block and object
keep no collision shape in the space, and nothing they could hit gets through.

The reference is the same scene with the gate off (RopeOptions(gate_shapes=False): every point's
shape in the space, as before the gate).
"""
from __future__ import annotations

import numpy as np
import pymunk
import pytest

from rope_sim import scenes
from rope_sim.core.ropes import RopeOptions
from rope_sim.core.ropes.shape_gate import LEAVE_FRAMES, MIN_POINTS
from rope_sim.core.ropes.shape_gate import gate_flips as _gate_flips
from rope_sim.core.world import World

from test_objects import box_level, crate

CHAINS = ["spring", "rigid"]
AWAY = LEAVE_FRAMES + 10  # frames after which the shapes far from everything have left the space
FINE = {"rope.segment_length": 0.1}  # ropes of MIN_POINTS points or more: the gate works on them


def gate_flips(x, inside, reach_in, reach_out, rows, idx, boxes, flips):
    """The kernel scanning the blocks at ``idx`` (no grid), a shape leaving at its first call away."""
    return _gate_flips(x, inside, np.zeros(len(inside), dtype=np.int64), 1, reach_in, reach_out, rows, idx,
                       np.zeros(0, dtype=np.int64), 0, 0, 0.0, 0.0, 1.0, boxes, flips)


def _ungated(world: World) -> World:
    world.rope.ctx.options = RopeOptions(gate_shapes=False)
    return world


def _consistent(world: World) -> None:
    """The space holds the partners' shapes and exactly the rope shapes the gate says are in."""
    rope = world.rope
    inside = [s for s, k in zip(rope.shapes, rope.gate.inside) if k]
    assert all(s in world.space.shapes for s in inside)
    assert not any(s in world.space.shapes for s, k in zip(rope.shapes, rope.gate.inside) if not k)
    assert len(world.space.shapes) == rope.gate.partners + len(inside)


@pytest.mark.parametrize("kind", CHAINS)
def test_a_swing_far_from_everything_moves_exactly_as_with_every_shape_in(kind):
    params = {"rope.segment_length": 0.05}
    gated = scenes.pendulum(kind, 10.0, 60.0, params)
    full = _ungated(scenes.pendulum(kind, 10.0, 60.0, params))
    n = len(gated.rope.shapes)
    fewest = n
    for _ in range(120):
        gated.step()
        full.step()
        fewest = min(fewest, gated.rope.gate.count_in())
        _consistent(gated)
    assert fewest < n // 4  # most points swung far from the walls without a shape in the space
    assert full.rope.gate.count_in() == n and full.rope.gate.open
    assert np.array_equal(gated.rope.points(), full.rope.points())
    assert np.array_equal(np.array(gated.avatar.body.velocity), np.array(full.avatar.body.velocity))


def _crate_thrown_at_a_hanging_rope(kind: str, gate: bool) -> tuple[World, list[int]]:
    world = World(box_level([crate(x=12.0, y=25.0, mass=2.0)], spawn=(20.0, 22.0)), {"rope.type": kind, **FINE})
    assert world.attach((20.0, 29.5)).ok
    if not gate:
        _ungated(world)
    world.step(AWAY)  # hanging still, every point far from the walls and from the crate
    box = world.objects.bodies[0]
    box.position = (12.0, 25.0)
    box.velocity = (15.0, 0.0)  # it reaches the rope in about half a second
    counts = []
    for _ in range(60):
        world.step()
        counts.append(world.rope.gate.count_in())
    return world, counts


@pytest.mark.parametrize("kind", CHAINS)
def test_a_crate_thrown_at_a_hanging_rope_hits_it_as_with_every_shape_in(kind):
    gated, counts = _crate_thrown_at_a_hanging_rope(kind, gate=True)
    full, _ = _crate_thrown_at_a_hanging_rope(kind, gate=False)
    n = len(gated.rope.shapes)
    assert counts[0] < n // 2  # before the crate came near, most shapes were out of the space
    assert max(counts) > counts[0]  # the points in its way took theirs back before it arrived
    box_g, box_f = gated.objects.bodies[0], full.objects.bodies[0]
    assert box_f.velocity.x < 14.99  # the reference: the crate hit the rope's points and lost speed to them
    assert np.allclose(np.array(box_g.position), np.array(box_f.position), atol=1e-6)
    assert np.allclose(np.array(box_g.velocity), np.array(box_f.velocity), atol=1e-5)
    assert np.allclose(gated.rope.points(), full.rope.points(), atol=1e-6)
    _consistent(gated)


def _thrown_then_slowed(kind: str, gate: bool) -> World:
    """The crate thrown at the hanging rope; just outside the reach of a 60 Hz frame the physics
    rate drops to 10 Hz (a live parameter): the next frame's reach is six times longer."""
    world = World(box_level([crate(x=12.0, y=25.0, mass=2.0)], spawn=(20.0, 22.0)),
                  {"rope.type": kind, "rope.mass": 2.0, **FINE})
    assert world.attach((20.0, 29.5)).ok
    if not gate:
        _ungated(world)
    world.step(AWAY)
    box = world.objects.bodies[0]
    box.position, box.velocity = (12.0, 25.0), (15.0, 0.0)
    while box.position.x < 18.3:
        world.step()
    world.set_params({"physics.rate": 10, "physics.substeps": 8})
    world.step(3)
    return world


@pytest.mark.parametrize("kind", CHAINS)
def test_a_lower_rate_set_while_a_crate_flies_at_the_rope_still_lets_it_hit(kind):
    gated, full = _thrown_then_slowed(kind, True), _thrown_then_slowed(kind, False)
    assert full.objects.bodies[0].velocity.x < 14.9  # the reference: it hit the rope
    assert np.allclose(np.array(gated.objects.bodies[0].velocity), np.array(full.objects.bodies[0].velocity),
                       atol=1e-5)
    assert np.allclose(gated.rope.points(), full.rope.points(), atol=1e-6)


def _crate_respawned_onto_the_rope(kind: str, gate: bool) -> World:
    """A crate whose start is where the rope hangs leaves the level; the World's fault check puts it
    back at its start, after the frame's substeps, onto points whose shapes were out."""
    world = World(box_level([crate(x=20.2, y=25.0, mass=2.0)], spawn=(30.0, 1.0)), {"rope.type": kind, **FINE})
    world.step(90)  # the crate falls from its start to the floor
    av = world.avatar.body
    av.position, av.velocity = (20.0, 22.0), (0.0, 0.0)
    assert world.attach((20.0, 29.5)).ok
    if not gate:
        _ungated(world)
    world.step(AWAY)
    world.objects.bodies[0].position = (-10.0, 5.0)  # out of the level: respawned at (20.2, 25)
    world.step()
    assert any(e["kind"] == "object_fault" for e in world.pop_events())
    world.step(5)
    return world


@pytest.mark.parametrize("kind", CHAINS)
def test_a_crate_respawned_onto_the_rope_meets_its_points_at_the_next_frame(kind):
    gated, full = _crate_respawned_onto_the_rope(kind, True), _crate_respawned_onto_the_rope(kind, False)
    assert gated.rope.gate.count_in() < len(gated.rope.shapes)  # the gate still holds some out
    assert np.allclose(gated.rope.points(), full.rope.points(), atol=1e-6)
    assert np.allclose(np.array(gated.objects.bodies[0].position), np.array(full.objects.bodies[0].position),
                       atol=1e-6)


@pytest.mark.parametrize("kind", CHAINS)
def test_a_shape_swapped_in_for_a_level_shape_opens_the_gate(kind):
    world = scenes.pendulum(kind, 10.0, 60.0, {"rope.segment_length": 0.1})
    world.step(AWAY)
    assert not world.rope.gate.open
    body = pymunk.Body(0.05, pymunk.moment_for_box(0.05, (0.4, 0.4)))
    body.position = (20.6, 20.0)
    box = pymunk.Poly.create_box(body, (0.4, 0.4))
    world.space.add(body, box)
    world.space.remove(world.level_shapes[-1])  # the same count of shapes as before
    world.step()
    assert world.rope.gate.open and world.rope.gate.count_in() == len(world.rope.shapes)


@pytest.mark.parametrize("kind", CHAINS)
def test_a_shape_the_gate_does_not_know_opens_it_for_good(kind):
    world = scenes.pendulum(kind, 10.0, 60.0, {"rope.segment_length": 0.1})
    world.step(AWAY)
    assert world.rope.gate.count_in() < len(world.rope.shapes)
    wall = pymunk.Segment(world.space.static_body, (30.0, 2.0), (30.0, 20.0), 0.05)  # a user's own shape
    world.space.add(wall)
    world.step()
    assert world.rope.gate.open
    assert world.rope.gate.count_in() == len(world.rope.shapes)
    assert all(s in world.space.shapes for s in world.rope.shapes)


@pytest.mark.parametrize("kind", CHAINS)
def test_reeling_in_and_out_with_shapes_held_out_keeps_the_space_consistent(kind):
    world = scenes.hanging(kind, length=8.0, params={"rope.reel_speed": 3.0, **FINE})
    assert world.rope.gate.count_in() == len(world.rope.shapes)  # (every shape in until the first frame)
    baseline = {"bodies": len(world.space.bodies) - len(world.rope.bodies),
                "shapes": len(world.space.shapes) - len(world.rope.shapes)}
    world.step(AWAY)  # (a rope hanging still skips its frames, the gate's too)
    held_out = removed_out = 0
    for move, frames in ((1, 60), (-1, 90)):  # out, then in past where it started
        world.set_input(0, move)
        for _ in range(frames):
            before = [s for s, k in zip(world.rope.shapes, world.rope.gate.inside) if not k]
            world.step()
            _consistent(world)
            held_out = max(held_out, len(world.rope.shapes) - world.rope.gate.count_in())
            removed_out += sum(1 for s in before if s not in world.rope.shapes)
    assert held_out > 0 and removed_out > 0  # reeling in took points whose shapes were out of the space
    assert not world.rope.gate.open  # the rope's own new points are not a stranger's shapes
    assert world.release()
    assert len(world.space.bodies) == baseline["bodies"]
    assert len(world.space.shapes) == baseline["shapes"]


def test_gate_flips_takes_a_shape_in_within_reach_and_out_beyond_the_far_reach():
    # points 1..3 of a chain at x = 1, 2, 3 (y = 0); one block [4, 5] x [-1, 1]; no moving box
    x = np.array([0j, 1 + 0j, 2 + 0j, 3 + 0j, 9 + 0j]).view(np.float64)
    rows = np.array([[4.0], [-1.0], [5.0], [1.0]])
    idx = np.zeros(1, dtype=np.int64)
    flips = np.zeros(3, dtype=np.int64)
    inside = np.array([True, True, False])
    # reach 1.5, far 2.5: point 3 (1 m away) comes in, point 2 (2 m) stays in, point 1 (3 m) goes out
    n = gate_flips(x, inside, 1.5, 2.5, rows, idx, np.zeros((0, 4)), flips)
    assert sorted(flips[:n].tolist()) == [0, 2]
    # a moving box right beside point 1 keeps it in
    n = gate_flips(x, inside, 1.5, 2.5, rows, idx, np.array([[0.5, -0.2, 0.8, 0.2]]), flips)
    assert sorted(flips[:n].tolist()) == [2]
    # a NaN position keeps its shape in
    x[2] = np.nan
    n = gate_flips(x, inside, 1.5, 2.5, rows, idx, np.zeros((0, 4)), flips)
    assert sorted(flips[:n].tolist()) == [2]


def test_the_grid_kernel_flips_what_the_scan_of_every_block_flips():
    # a large level's gate (BlockGrid cells) against the scan of all its blocks, at random points,
    # some far outside the grid and one at a coordinate too large for an integer cell
    from rope_sim.core.ropes.contact import BlockSet

    rng = np.random.default_rng(7)

    class B:
        def __init__(self, x0, y0, w, h):
            self.x0, self.y0, self.x1, self.y1 = x0, y0, x0 + w, y0 + h

    blocks = BlockSet([B(*rng.uniform(0, 60, 2), *rng.uniform(0.2, 3.0, 2)) for _ in range(300)])
    grid = blocks.grid
    assert grid is not None
    pts = np.concatenate(([0j], rng.uniform(-10, 70, 400) + 1j * rng.uniform(-10, 70, 400), [1e300 + 5j, 0j]))
    x = pts.view(np.float64)
    inside = rng.random(len(pts) - 2) < 0.5
    boxes = np.array([[30.0, 30.0, 31.0, 31.0]])
    a, b = np.zeros(len(inside), dtype=np.int64), np.zeros(len(inside), dtype=np.int64)
    for reach in (0.3, 1.1, 2.9):
        n = gate_flips(x, inside, reach, 2.0 * reach, blocks.rows, blocks.every, boxes, a)
        m = _gate_flips(x, inside, np.zeros(len(inside), dtype=np.int64), 1, reach, 2.0 * reach, grid.rows,
                        grid.blocks, grid.start, grid.nx, grid.ny, grid.ox, grid.oy, grid.cell, boxes, b)
        assert 0 < n < len(inside)
        assert sorted(a[:n].tolist()) == sorted(b[:m].tolist())


@pytest.mark.parametrize("kind", CHAINS)
def test_a_swing_through_a_field_of_pegs_on_a_large_level_hits_them_as_with_every_shape_in(kind):
    # 96 one-tile pegs (a level of 64 blocks or more looks its blocks up by grid cell)
    pegs = [(c, r) for c in range(30, 78, 4) for r in range(16, 48, 4)]
    level = scenes.open_box(extra_solid=pegs)
    assert len(level.blocks) >= 64
    gated = scenes.pendulum(kind, length=8.0, angle_deg=80.0, params=FINE, level=level)
    full = _ungated(scenes.pendulum(kind, length=8.0, angle_deg=80.0, params=FINE, level=level))
    assert gated.block_set.grid is not None
    fewest, most = len(gated.rope.shapes), 0
    for _ in range(90):
        gated.step()
        full.step()
        fewest, most = min(fewest, gated.rope.gate.count_in()), max(most, gated.rope.gate.count_in())
        _consistent(gated)
    assert fewest < most  # shapes went out and came back in as the rope swept the pegs
    assert np.allclose(gated.rope.points(), full.rope.points(), atol=1e-6)


@pytest.mark.parametrize("kind", CHAINS)
def test_reeling_in_the_points_whose_shapes_were_added_last_keeps_the_gate_closed(kind):
    # the avatar stands on the floor under a long rope: the points near it keep their shapes, the
    # last of which is the space's newest; reeling in removes those points first
    world = World(box_level(spawn=(20.0, 1.0)), {"rope.type": kind, "rope.max_length": 30.0, "rope.reel_speed": 2.0})
    world.step(30)
    assert world.attach((20.0, 29.5)).ok
    world.step(AWAY)
    n0 = len(world.rope.shapes)
    assert world.rope.gate.count_in() < n0 // 4
    world.set_input(0, -1)
    for _ in range(30):
        world.step()
        _consistent(world)
    assert len(world.rope.shapes) < n0  # points went
    assert not world.rope.gate.open and world.rope.gate.count_in() < len(world.rope.shapes) // 4


@pytest.mark.parametrize("kind", CHAINS)
def test_a_chain_shorter_than_the_gates_minimum_keeps_every_shape_in(kind):
    # 30 points: the gate would cost about what holding their shapes out saves
    world = World(box_level(spawn=(20.0, 22.0)), {"rope.type": kind})
    assert world.attach((20.0, 29.5)).ok
    assert len(world.rope.shapes) < MIN_POINTS
    world.set_input(1, 0)  # swinging, far from the walls
    for _ in range(AWAY):
        world.step()
        assert world.rope.gate.count_in() == len(world.rope.shapes)
    assert not world.rope.gate.open


@pytest.mark.parametrize("kind", CHAINS)
def test_reeling_in_below_the_gates_minimum_puts_every_shape_back(kind):
    world = scenes.pendulum(kind, 7.0, 60.0, {"rope.segment_length": 0.1, "rope.reel_speed": 3.0})
    world.step(AWAY)
    assert len(world.rope.shapes) >= MIN_POINTS and world.rope.gate.count_in() < len(world.rope.shapes)
    world.set_input(0, -1)
    while len(world.rope.shapes) >= MIN_POINTS - 1:
        world.step()
    world.step()
    _consistent(world)
    assert world.rope.gate.count_in() == len(world.rope.shapes) and not world.rope.gate.open
