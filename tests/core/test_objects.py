"""Level objects (issue 8): crates, moving platforms, conveyors, levers; ropes attached to them.

References are analytic (path kinematics, momentum, mass ratios, surface speeds), not the code.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.core.level import Level, LevelError, LevelObject, load_level
from rope_sim.core.objects import OBJECT_TYPES, parse_objects
from rope_sim.core.scenario import parse_scenario, run
from rope_sim.core.world import World

REPO = Path(__file__).resolve().parents[2]
PLAYGROUND = REPO / "levels" / "playground.tmx"
KINDS = ["spring", "rigid", "straight"]
TILE = 0.5


def box_level(objects=(), spawn=(10.0, 1.0), path="test.tmx", cols=80, rows=60):
    """A walled 40 m x 30 m box (0.5 m tiles): floor top y = 0.5, ceiling underside y = 29.5."""
    solid = np.zeros((rows, cols), dtype=bool)
    solid[0, :] = solid[-1, :] = True
    solid[:, 0] = solid[:, -1] = True
    return Level.from_grid(solid, TILE, spawn, objects=list(objects), path=path)


def crate(name="crate", x=16.0, y=10.0, size=0.5, **props):
    return LevelObject(name, "crate", x, y, size, size, props)


def momentum(world) -> np.ndarray:
    bodies = [world.avatar.body] + [b for b, _, _ in world.objects.boxes]
    bodies += list(getattr(world.rope, "bodies", []))
    return sum((b.mass * np.array(b.velocity) for b in bodies), np.zeros(2))


# --- moving platforms -------------------------------------------------------------------

def platform_position(t, start, end, speed):
    """Ping-pong at constant speed between start and end (the reference)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.hypot(*(end - start)))
    u = (speed * t) % (2 * length)
    s = u if u <= length else 2 * length - u
    return start + (end - start) * s / length


def test_platform_moves_ping_pong_along_its_path():
    plat = LevelObject("p", "platform", 10.0, 20.0, 2.0, 0.32, {"dx": 4.0, "dy": -1.0, "speed": 2.0})
    world = World(box_level([plat]))
    body = world.objects.bodies[0]
    for _ in range(8):
        world.step(30)
        expected = platform_position(world.t, (10.0, 20.0), (14.0, 19.0), 2.0)
        np.testing.assert_allclose(tuple(body.position), expected, atol=1e-9)
    assert body.angle == 0.0


def test_polyline_platform_follows_its_points():
    path = ((5.0, 5.0), (5.0, 9.0), (8.0, 9.0))  # 4 m up, 3 m right: 7 m
    plat = LevelObject("lift", "platform", 6.5, 7.0, 3.0, 4.0, {"speed": 1.0, "width": 1.0, "height": 0.3},
                       path, "polyline")
    world = World(box_level([plat]))
    body = world.objects.bodies[0]
    world.step(60 * 5)  # 5 m along: 1 m to the right of the corner
    np.testing.assert_allclose(tuple(body.position), (6.0, 9.0), atol=1e-9)
    world.step(60 * 4)  # 9 m: 2 m back from the far end
    np.testing.assert_allclose(tuple(body.position), (6.0, 9.0), atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_anchor_follows_a_moving_platform(kind):
    # The avatar hangs 5 m below a platform gliding right at 1 m/s under the ceiling.
    plat = LevelObject("p", "platform", 14.0, 25.0, 3.0, 0.4, {"dx": 6.0, "speed": 1.0})
    world = World(box_level([plat], spawn=(14.5, 19.8)), {"rope.type": kind})
    res = world.attach((14.5, 24.8))  # the platform's underside
    assert res.ok, res.reason
    assert world.rope.anchor.body is world.objects.bodies[0]
    for _ in range(6):
        world.step(30)
        expected = platform_position(world.t, (14.5, 24.8), (20.5, 24.8), 1.0)
        np.testing.assert_allclose(world.rope.anchor.world(), expected, atol=1e-9)
        np.testing.assert_allclose(world.rope.points()[0], expected, atol=1e-9)
    assert world.rope is not None
    # the platform dragged the avatar along (it swings behind, but it moved right)
    assert world.avatar.body.position.x > 15.0


def _swing_energy_drift(world, anchor_body, seconds: float) -> float:
    """Largest change of the mechanical energy of avatar and rope in the anchor body's frame
    (velocities relative to it), over ``seconds`` after the first second, as a fraction of the
    60° swing's energy. Undamped: what the rope's solver adds or takes."""
    rope, b = world.rope, world.avatar.body
    m, g, length = b.mass, world.params["gravity"], rope.rest_length

    def energy():
        u = complex(*anchor_body.velocity)
        v = complex(*b.velocity) - u
        x, vr = rope._x[1:-1], rope._v[1:-1] - u
        d = np.abs(np.diff(rope._x))
        return (0.5 * m * abs(v) ** 2 + m * g * b.position.y + rope.node_mass * g * float(np.sum(x.imag))
                + 0.5 * rope.node_mass * float(np.sum(np.abs(vr) ** 2))
                + (float(np.sum(0.5 * rope._stiffness / rope.rest * (d - rope.rest) ** 2)) if rope.compliant else 0.0))

    world.step(60)
    e0, worst = energy(), 0.0
    for _ in range(int(seconds * 60)):
        world.step()
        worst = max(worst, abs(energy() - e0))
    return worst / (m * g * length * (1 - math.cos(math.radians(60.0))))


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_a_swing_from_a_gliding_platform_keeps_its_energy_as_one_from_the_ceiling(kind):
    # A 5 m undamped chain released at 60° under a platform gliding right at 1 m/s: in the
    # platform's frame it is the same pendulum as one under the ceiling, and keeps its energy as
    # well (the swing restoration acts in the anchor's frame). With the plain closest-point
    # projection on a moving anchor it lost 37 % of it in 20 s.
    params = {"rope.type": kind, "rope.damping": 0.0, "avatar.mass": 5.0}
    th = math.radians(60.0)
    worlds = []
    plat = LevelObject("p", "platform", 5.0, 25.0, 3.0, 0.4, {"dx": 30.0, "speed": 1.0})
    for ax, ay, objects in ((5.5, 24.8, [plat]), (5.5, 29.5, [])):  # under the platform; under the ceiling
        world = World(box_level(objects, spawn=(ax + 5.0 * math.sin(th), ay - 5.0 * math.cos(th))), params)
        assert world.attach((ax, ay)).ok
        worlds.append(world)
    moving, still = worlds
    drift_moving = _swing_energy_drift(moving, moving.objects.bodies[0], 20.0)
    drift_still = _swing_energy_drift(still, still.space.static_body, 20.0)
    assert drift_still < 0.01
    assert drift_moving < 2.0 * drift_still


def test_a_straight_rope_from_a_gliding_platform_keeps_its_energy():
    # The straight rope's 5 m swing under a platform gliding right at 1 m/s, the avatar starting
    # at the platform's speed, undamped, 20 s at 60 Hz x 2: integrated in the platform's frame
    # (StraightRope._fly_carried), it keeps its energy there to 1e-6 of the swing's, as under a
    # static anchor. Projected on the moving anchor it lost 49 % of it.
    th = math.radians(60.0)
    ax, ay = 5.5, 24.8  # the platform's underside
    plat = LevelObject("p", "platform", 5.0, 25.0, 3.0, 0.4, {"dx": 30.0, "speed": 1.0})
    world = World(box_level([plat], spawn=(ax + 5.0 * math.sin(th), ay - 5.0 * math.cos(th))),
                  {"rope.type": "straight", "rope.damping": 0.0, "avatar.mass": 5.0})
    assert world.attach((ax, ay)).ok
    b, rope, body = world.avatar.body, world.rope, world.objects.bodies[0]
    b.velocity = (1.0, 0.0)
    g = world.params["gravity"]

    def energy():
        v = complex(*b.velocity) - complex(*body.velocity)
        return 0.5 * 5.0 * abs(v) ** 2 + 5.0 * g * b.position.y + rope.energy(g)

    world.step()
    e0, worst = energy(), 0.0
    for _ in range(20 * 60):
        world.step()
        worst = max(worst, abs(energy() - e0))
    assert world.rope is rope and not rope.pivots
    assert b.position.x > 20.0  # carried along
    assert worst / (5.0 * g * 5.0 * (1 - math.cos(th))) < 1e-6


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_a_slack_rope_from_a_gliding_platform_does_not_push_the_standing_avatar_back(kind):
    # The avatar stands on the floor under a platform gliding right at 0.5 m/s, its rope paid out
    # slack for a second. The rope can pull it along (right) but never push it (left): the swing
    # restoration does not turn the chain while the feet hold the avatar on the ground. (With
    # it, the turn in the platform's frame slid the avatar back by 6 cm.)
    plat = LevelObject("p", "platform", 10.0, 4.0, 3.0, 0.4, {"dx": 8.0, "speed": 0.5})
    world = World(box_level([plat], spawn=(10.0, 0.8)), {"rope.type": kind})
    world.step(30)
    x0 = world.avatar.body.position.x
    assert world.attach((10.0, 3.8)).ok
    world.set_input(0, 1)
    world.step(30)
    world.set_input(0, 0)
    xs, grounded = [], 0
    for _ in range(600):
        world.step()
        xs.append(world.avatar.body.position.x)
        grounded += world.avatar.on_ground
    assert world.rope is not None and grounded > 100
    assert xs[-1] > x0 + 1.0  # pulled along
    assert min(xs) > x0 - 1e-4


def test_a_straight_rope_bent_round_a_floating_crate_keeps_its_rest_length():
    # No gravity; the avatar flies past a free crate and the straight rope bends round it. The
    # pull moves the crate, so the fixed segment's length changes; the rope slides over the
    # pivot and its whole rest length stays as it was, and the tension is EA times the whole
    # rope's strain. (The moving segment's rest length used to catch up only a substep later, so
    # the rest length read at the frame's end strayed by 7e-5 of itself.)
    ea = 2e4
    world = World(box_level([crate(x=5.0, y=10.3, size=0.5, mass=2.0)], spawn=(10.0, 9.0)),
                  {"gravity": 0.0, "rope.type": "straight", "rope.stiffness": ea, "rope.damping": 0.0})
    assert world.attach((0.5, 10.0)).ok
    world.avatar.body.velocity = (2.0, 6.0)
    rope, body = world.rope, world.objects.bodies[0]
    r0 = rope.rest_length
    bent = 0
    for _ in range(240):
        world.step()
        if any(p.anchor.body is body for p in rope.pivots):
            bent += 1
            assert abs(rope.rest_length - r0) <= 1e-12 * r0
            if rope.tension > 1.0:
                assert rope.tension == pytest.approx(ea * (rope.length / rope.rest_length - 1.0), rel=1e-9)
    assert world.rope is rope and bent > 100


def test_reeling_under_a_gliding_platform_pulls_as_under_the_ceiling():
    # A straight rope hanging 6 m under a platform gliding at 1 m/s (the avatar moving with it),
    # reeled in at the default speed for a second: in the platform's frame it is the same rope
    # as one hanging under the ceiling, so the tensions match frame by frame. (The carried
    # flight once ran in the last reel substep of each frame, with the rest length it had just
    # changed: the mean tension read 148 N against 162 N.)
    tensions = []
    for ax, ay, objects in ((5.5, 24.8, [LevelObject("p", "platform", 5.0, 25.0, 3.0, 0.4,
                                                       {"dx": 30.0, "speed": 1.0})]),
                            (5.5, 29.5, [])):
        world = World(box_level(objects, spawn=(ax, ay - 6.0)), {"rope.type": "straight"})
        assert world.attach((ax, ay)).ok
        if objects:
            world.avatar.body.velocity = (1.0, 0.0)
        world.step(120)  # settled, hanging
        seen = []
        world.set_input(0, -1)
        for _ in range(60):
            world.step()
            seen.append(world.rope.tension)
        tensions.append(np.array(seen))
    carried, still = tensions
    assert still.mean() > 100.0  # the winch pulls (the avatar weighs 49 N)
    np.testing.assert_allclose(carried, still, rtol=1e-6)


def _frames_until_asleep(world, body, most=300) -> int:
    frames = 0
    while not body.is_sleeping and frames < most:
        world.step()
        frames += 1
    return frames


@pytest.mark.parametrize("kind", ["spring", "rigid"])
@pytest.mark.parametrize("when", ["asleep", "idle"])
def test_a_chain_wakes_the_space_and_sleep_counts_from_zero_once_it_goes(kind, when):
    # attached once the crate sleeps, or while it is still awake but has been idle for 0.3 s
    params = {"rope.type": kind}
    probe = World(box_level([crate(x=16.0, y=1.25)]), params, avatar_start=(10.0, 1.0))
    asleep_at = _frames_until_asleep(probe, probe.objects.boxes[0][0])
    world = World(box_level([crate(x=16.0, y=1.25)]), params, avatar_start=(10.0, 1.0))
    box = world.objects.boxes[0][0]
    world.step(asleep_at + 10 if when == "asleep" else asleep_at - 18)
    assert box.is_sleeping == (when == "asleep")
    assert world.attach((10.0, 29.5)).ok
    world.step()
    assert not box.is_sleeping and not world.avatar.body.is_sleeping  # nothing sleeps while a rope exists
    world.step(60)
    assert world.release()
    assert _frames_until_asleep(world, box) == 30  # pymunk's 0.5 s of rest at 60 Hz, counted from the release


def test_an_explicit_spring_chain_wakes_the_space_before_its_first_forces():
    # (the explicit force law writes the bodies before pymunk steps them, in pre_substep)
    world = World(box_level([crate(x=16.0, y=1.25)]), {"rope.type": "spring", "rope.spring_method": "explicit"},
                  avatar_start=(10.0, 1.0))
    box = world.objects.boxes[0][0]
    _frames_until_asleep(world, box)
    assert box.is_sleeping
    assert world.attach((10.0, 29.5)).ok
    world.rope.pre_substep(world.dt / world.params["physics.substeps"])
    assert not box.is_sleeping


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_sleeping_crates_stay_where_they_rest_when_a_chain_attaches_far_away(kind):
    # (pymunk's batch writes once woke sleeping bodies while iterating the space's bodies, and
    # handed some of them another body's row: a crate of the stack jumped onto another)
    level = box_level([crate("a", 16.0, 1.25), crate("b", 20.0, 3.0), crate("c", 24.0, 6.0),
                       crate("s1", 30.0, 0.76), crate("s2", 30.0, 1.27), crate("s3", 30.0, 1.78)])
    world = World(level, {"rope.type": kind}, avatar_start=(10.0, 1.0))
    world.step(240)
    boxes = [b for b, _, _ in world.objects.boxes]
    assert all(b.is_sleeping for b in boxes)
    before = np.array([tuple(b.position) for b in boxes])
    assert world.attach((10.0, 29.5)).ok
    world.step(10)
    after = np.array([tuple(b.position) for b in boxes])
    assert np.abs(after - before).max() < 1e-3


def test_platform_carries_the_avatar():
    plat = LevelObject("p", "platform", 10.0, 3.0, 3.0, 0.3, {"dx": 5.0, "speed": 1.0})
    world = World(box_level([plat], spawn=(10.0, 3.5)))
    world.step(30)  # land on it
    x0 = world.avatar.body.position.x
    world.step(120)
    assert world.avatar.on_ground
    assert world.avatar.body.position.x - x0 == pytest.approx(2.0, abs=0.03)


# --- pulling crates -----------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_reeling_pulls_a_light_crate_to_the_avatar(kind):
    light = crate("light", x=15.25, y=0.75, mass=1.0)  # on the floor, 5 m right of the avatar
    world = World(box_level([light], spawn=(10.0, 0.8)), {"rope.type": kind})
    world.step(30)
    res = world.fire()  # facing right: hits the crate's face
    assert res.ok, res.reason
    assert world.rope.anchor.body is world.objects.bodies[0]
    ax, cx = world.avatar.body.position.x, world.objects.bodies[0].position.x
    world.set_input(0, -1)  # reel in
    world.step(90)
    assert world.objects.bodies[0].position.x < cx - 1.5  # the crate came
    # the avatar roughly stayed: its ground control holds velocity, not position, so the
    # projection's pull makes it creep a little
    assert abs(world.avatar.body.position.x - ax) < 0.2


@pytest.mark.parametrize("kind", KINDS)
def test_reeling_to_a_heavy_crate_pulls_the_avatar(kind):
    heavy = crate("heavy", x=15.5, y=1.0, size=1.0, mass=2000.0)
    world = World(box_level([heavy], spawn=(10.0, 0.8)), {"rope.type": kind})
    world.step(30)
    assert world.fire().ok
    ax, cx = world.avatar.body.position.x, world.objects.bodies[0].position.x
    world.set_input(0, -1)
    world.step(90)
    assert world.avatar.body.position.x > ax + 1.5  # the avatar went
    assert abs(world.objects.bodies[0].position.x - cx) < 0.02  # the crate stayed


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("crate_mass", [0.5, 5.0, 500.0])
def test_reeling_in_free_flight_moves_each_end_by_the_inverse_mass_ratio(kind, crate_mass):
    # No gravity: avatar (5 kg) and crate tug at each other; the centre of mass stays put, so
    # the displacements are in the ratio of the masses.
    world = World(box_level([crate(mass=crate_mass)], spawn=(10.0, 10.0)), {"gravity": 0.0, "rope.type": kind})
    assert world.attach((15.75, 10.0)).ok
    ab, cb = world.avatar.body, world.objects.bodies[0]
    ax, cx = ab.position.x, cb.position.x
    world.set_input(0, -1)
    world.step(60)
    world.set_input(0, 0)
    world.step(60)  # let the winch stop and the tug settle
    da, dc = ab.position.x - ax, cb.position.x - cx
    assert da > 0 and dc < 0
    rope_mass = world.params["rope.mass"] if kind != "straight" else 0.0
    assert -dc / da == pytest.approx(5.0 / crate_mass, rel=0.02 + 2 * rope_mass / min(crate_mass, 5.0))


@pytest.mark.parametrize("kind", KINDS)
def test_momentum_is_conserved_between_avatar_and_crate_in_free_flight(kind):
    world = World(box_level([crate(mass=2.0)], spawn=(10.0, 10.0)), {"gravity": 0.0, "rope.type": kind})
    assert world.attach((15.75, 10.1)).ok  # a little off-centre: the crate also spins
    world.avatar.body.velocity = (-3.0, 1.0)  # flying apart: the rope goes taut and they tug
    world.objects.bodies[0].velocity = (1.0, -0.5)
    p0 = momentum(world)
    drift, tension = 0.0, 0.0
    for _ in range(180):
        world.step()
        drift = max(drift, float(np.max(np.abs(momentum(world) - p0))))
        tension = max(tension, world.rope.tension)
    assert tension > 10.0  # they did tug
    assert abs(world.objects.bodies[0].angular_velocity) > 1e-3
    assert drift < 1e-6 * float(np.hypot(*(5.0 * np.array([3.0, 1.0]))))


@pytest.mark.parametrize("kind", KINDS)
def test_reeling_to_a_fixed_anchor_pulls_the_avatar_up(kind):
    world = scenes.hanging(kind)  # static anchor on the ceiling slab, 6 m above the avatar
    world.step(60)
    y0 = world.avatar.body.position.y
    world.set_input(0, -1)
    world.step(90)
    assert world.avatar.body.position.y > y0 + 2.0
    assert world.rope.anchor.world()[1] == scenes.ANCHOR[1]


# --- breaking ---------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_rope_snaps_above_break_tension_and_not_below(kind):
    weight = 5.0 * 9.81  # the avatar hangs at rest: tension = m g
    world = scenes.hanging(kind, params={"rope.damping": 400.0})
    world.step(240)  # settle
    assert world.rope.tension == pytest.approx(weight, rel=0.03)
    world.set_params({"rope.break_tension": 1.1 * weight})
    world.step(120)
    assert world.rope is not None
    assert not [e for e in world.pop_events() if e["kind"] in ("rope_snapped", "rope_released")]
    world.set_params({"rope.break_tension": 0.9 * weight})
    world.step()
    assert world.rope is None
    ev = [e for e in world.pop_events() if e["kind"] == "rope_snapped"]
    assert len(ev) == 1 and ev[0]["tension"] > 0.9 * weight and ev[0]["break_tension"] == 0.9 * weight


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("limit, snaps", [(5.0, True), (1.0e6, False)])
def test_rope_between_avatar_and_crate_snaps_when_they_tug_too_hard(kind, limit, snaps):
    world = World(box_level([crate(mass=2.0)], spawn=(10.0, 10.0)),
                  {"gravity": 0.0, "rope.type": kind, "rope.break_tension": limit})
    assert world.attach((15.75, 10.0)).ok
    world.avatar.body.velocity = (-3.0, 0.0)
    world.step(120)
    assert (world.rope is None) == snaps
    assert any(e["kind"] == "rope_snapped" for e in world.pop_events()) == snaps
    if snaps:  # the jerk snapped it: both fly on freely, the crate pulled along to the left
        assert world.avatar.body.velocity.x < 0.0 and world.objects.bodies[0].velocity.x < 0.0


# --- conveyor and lever -------------------------------------------------------------------

@pytest.mark.parametrize("speed", [1.5, -2.0])
def test_conveyor_moves_a_crate_at_its_surface_speed(speed):
    belt = LevelObject("belt", "conveyor", 20.0, 0.75, 16.0, 0.5, {"surface_speed": speed})
    box = crate("c", x=20.0, y=1.25, size=0.5, mass=2.0)
    world = World(box_level([belt, box], spawn=(4.0, 0.8)))
    world.step(60)
    x0 = world.objects.bodies[1].position.x
    world.step(60)
    assert world.objects.bodies[1].velocity.x == pytest.approx(speed, rel=1e-3)
    assert world.objects.bodies[1].position.x - x0 == pytest.approx(speed, rel=1e-2)


def test_conveyor_moves_the_avatar_at_its_surface_speed():
    belt = LevelObject("belt", "conveyor", 20.0, 0.75, 16.0, 0.5, {"surface_speed": 1.5})
    world = World(box_level([belt], spawn=(20.0, 1.4)))
    world.step(60)
    assert world.avatar.on_ground
    assert world.avatar.body.velocity.x == pytest.approx(1.5, rel=1e-3)


@pytest.mark.parametrize("kind", KINDS)
def test_lever_turns_when_the_rope_pulls_its_end(kind):
    # A 4 m plank pinned at its centre (20, 20); the avatar hangs from its right end.
    lever = LevelObject("lever", "lever", 20.0, 20.0, 4.0, 0.2, {"mass": 3.0, "min_angle": -20.0, "max_angle": 20.0})
    world = World(box_level([lever], spawn=(21.8, 15.0)), {"rope.type": kind})
    assert world.attach((21.8, 19.9)).ok
    plank = world.objects.bodies[0]
    world.step(120)
    # clockwise (negative) down to the limit, the pin holds the centre
    # (pymunk's joints are soft: a couple of degrees and centimetres under a 90 N·m load)
    assert plank.angle == pytest.approx(math.radians(-20.0), abs=0.05)
    np.testing.assert_allclose(tuple(plank.position), (20.0, 20.0), atol=0.03)
    # and the anchor went down with the end
    assert world.rope.anchor.world()[1] < 19.9 - 0.4


def test_lever_pivot_offset_and_free_rotation():
    # Pinned 1 m left of its centre and free: the plank falls clockwise under its own weight.
    lever = LevelObject("see", "lever", 20.0, 20.0, 4.0, 0.2, {"pivot_x": -1.0})
    world = World(box_level([lever]))
    plank = world.objects.bodies[0]
    world.step(30)
    assert plank.angle < -0.2
    pin = plank.local_to_world((-1.0, 0.0))
    assert (pin.x, pin.y) == pytest.approx((19.0, 20.0), abs=1e-3)
    # and it stays pinned while the plank swings on (pymunk's default pin stiffness: 6 mm)
    worst = 0.0
    for _ in range(90):
        world.step()
        pin = plank.local_to_world((-1.0, 0.0))
        worst = max(worst, math.hypot(pin.x - 19.0, pin.y - 20.0))
    assert worst < 2e-3


# --- straight rope wrapping moving boxes ----------------------------------------------------

def test_straight_rope_wraps_a_platform_that_moves_into_it():
    plat = LevelObject("p", "platform", 17.0, 22.0, 1.0, 0.3, {"dx": 6.0, "speed": 1.0})
    lv = scenes.open_box()
    world = World(Level.from_grid(lv.solid, lv.tile_size, lv.spawn, objects=[plat]), {"rope.type": "straight"},
                  (20.0, 19.0))
    assert world.attach(scenes.ANCHOR).ok
    body = world.objects.bodies[0]
    wrapped = False
    for _ in range(300):
        world.step()
        rope = world.rope
        wrapped |= any(p.anchor.body is body for p in rope.pivots)
        # no segment of the rope passes through the platform
        pts = rope.points()
        local = np.array([tuple(body.world_to_local(tuple(p))) for p in pts])
        for a, b in zip(local[:-1], local[1:]):
            for t in np.linspace(0.0, 1.0, 21):
                q = a + t * (b - a)
                assert not (abs(q[0]) < 0.5 - 0.01 and abs(q[1]) < 0.15 - 0.01)
    assert wrapped
    assert world.avatar.body.position.x > 20.5  # the platform dragged the rope and the avatar along


# --- levels, validation ------------------------------------------------------------------

def test_a_level_without_objects_builds_none():
    world = World(box_level())
    assert world.objects is None
    assert "objects" not in world.sample()


def test_decoration_is_ignored_and_unknown_types_are_errors():
    deco = LevelObject("sign", "", 5.0, 5.0, 1.0, 1.0, {"text": "hello"})
    assert World(box_level([deco])).objects is None
    with pytest.raises(LevelError, match=r"test\.tmx.*'ghost'.*unknown object type"):
        World(box_level([LevelObject("ghost", "spook", 5.0, 5.0, 1.0, 1.0)]))


BAD = [
    ("crate", {"mass": -1.0}, "rect", "'mass' must be > 0"),
    ("crate", {"mass": 0.0}, "rect", "'mass' must be > 0"),
    ("crate", {"mass": "heavy"}, "rect", "'mass' must be a number"),
    ("crate", {"mass": float("nan")}, "rect", "finite"),
    ("crate", {"colour": "red"}, "rect", "unknown property 'colour'"),
    ("crate", {}, "ellipse", "must be a rectangle"),
    ("crate", {"friction": -0.1}, "rect", "'friction' must be >= 0"),
    ("platform", {"speed": 1.0}, "rect", "zero length"),  # no dx/dy: a one-point path
    ("platform", {"dx": 2.0, "speed": 0.0}, "rect", "'speed' must be > 0"),
    ("platform", {"dx": 2.0, "speed": -1.0}, "rect", "'speed' must be > 0"),
    ("platform", {"speed": 1.0}, "polyline1", "zero length"),
    ("platform", {"dx": 1.0}, "polyline", "either as a polyline or as dx/dy"),
    ("platform", {"width": 0.0}, "polyline", "'width' must be > 0"),
    ("conveyor", {"surface_speed": 1e9}, "rect", "'surface_speed' must be <= 100"),
    ("lever", {"min_angle": 30.0, "max_angle": -30.0}, "rect", "min_angle 30 exceeds max_angle -30"),
    ("lever", {"pivot_x": 5.0}, "rect", "outside the plank"),
    ("lever", {"mass": -3.0}, "rect", "'mass' must be > 0"),
]


@pytest.mark.parametrize("otype, props, shape, message", BAD, ids=lambda v: str(v)[:30])
def test_bad_object_properties_name_file_and_object(otype, props, shape, message):
    pts = ()
    if shape == "polyline":
        pts, shape = ((5.0, 5.0), (8.0, 5.0)), "polyline"
    elif shape == "polyline1":
        pts, shape = ((5.0, 5.0),), "polyline"
    obj = LevelObject("thing7", otype, 6.0, 6.0, 2.0, 0.4, props, pts, shape)
    with pytest.raises(LevelError) as err:
        World(box_level([obj], path="levels/bad_level.tmx"))
    text = str(err.value)
    assert text.startswith("levels/bad_level.tmx: ")
    assert "object 'thing7'" in text and f"type '{otype}'" in text
    assert message in text


def test_crate_inside_the_solid_is_an_error():
    with pytest.raises(LevelError, match="'stuck'.*overlaps the solid"):
        World(box_level([crate("stuck", x=10.0, y=0.4)]))


def test_bad_object_in_a_tmx_file_names_the_file(tmp_path):
    text = PLAYGROUND.read_text(encoding="utf-8").replace(
        '<property name="mass" type="float" value="1"/>', '<property name="mass" type="float" value="-1"/>')
    path = tmp_path / "broken.tmx"
    path.write_text(text, encoding="utf-8")
    level = load_level(path)
    with pytest.raises(LevelError, match=r"broken\.tmx: object 'light_crate'.*'mass' must be > 0"):
        World(level)


def test_object_types_are_documented():
    doc = (REPO / "docs" / "objects.md").read_text(encoding="utf-8")
    for t in OBJECT_TYPES:
        assert f"`{t}`" in doc
    for prop in ("mass", "friction", "speed", "dx", "dy", "surface_speed", "pivot_x", "pivot_y",
                 "min_angle", "max_angle", "width", "height"):
        assert f"`{prop}`" in doc


# --- the playground ------------------------------------------------------------------------

def test_playground_is_up_to_date_with_its_generator():
    from rope_sim.tools import make_playground_level as gen

    assert PLAYGROUND.read_text(encoding="utf-8") == gen.render_tmx()
    np.testing.assert_array_equal(load_level(PLAYGROUND).solid, np.array(gen.grid(), dtype=bool))


def test_playground_has_every_object_type():
    level = load_level(PLAYGROUND)
    assert (level.width, level.height, level.pixels_per_meter) == (32.0, 17.92, 50.0)
    specs = parse_objects(level)
    assert {s.type for s in specs} == set(OBJECT_TYPES)
    masses = sorted(s.mass for s in specs if s.type == "crate")
    assert masses[0] <= 2.0 and masses[-1] >= 100.0  # a light and a heavy crate
    ceiling = min(b.y0 for b in level.blocks if b.y1 == level.height)
    assert any(s.type == "platform" and s.y > 0.6 * ceiling and s.path[0][1] == s.path[-1][1] for s in specs)


def _pull_light_crate(kind: str, params: dict | None = None) -> dict:
    """The playground: fire right at the light crate and reel it in for 1.9 s."""
    return run(parse_scenario({
        "description": "fire right at the light crate and reel it in",
        "level": str(PLAYGROUND), "duration": 3.0, "params": {"rope.type": kind, **(params or {})},
        "inputs": [{"t": 0.5, "fire": True}, {"t": 0.6, "move": [0, -1]}, {"t": 2.5, "move": [0, 0]}],
    }, str(REPO / "scenarios" / "playground_pull.yaml")))


@pytest.mark.parametrize("kind", KINDS)
def test_playground_scenario_pulls_in_the_light_crate(kind):
    out = _pull_light_crate(kind)
    kinds = [e["kind"] for e in out["events"]]
    assert "rope_attached" in kinds and "object_fault" not in kinds and "rope_fault" not in kinds
    first, last = out["samples"][0], out["samples"][-1]
    start = {o["name"]: o for o in first["objects"]}
    end = {o["name"]: o for o in last["objects"]}
    assert end["light_crate"]["x"] < start["light_crate"]["x"] - 1.5
    assert abs(last["avatar"]["x"] - first["avatar"]["x"]) < 0.2
    assert end["heavy_crate"]["x"] == pytest.approx(start["heavy_crate"]["x"], abs=0.01)


@pytest.mark.parametrize("substeps", [2, 4])
@pytest.mark.parametrize("kind", KINDS)
def test_the_feet_hold_while_reeling_in_the_light_crate(kind, substeps):
    # The rope's projection moves the avatar after pymunk's contacts: reeling the crate in dragged
    # the standing avatar 0.28 m (straight; 0.18 m at 4 substeps), 0.09 m (spring) and 0.02 m
    # (rigid) before its feet held.
    out = _pull_light_crate(kind, {"physics.substeps": substeps})
    first, last = out["samples"][0], out["samples"][-1]
    crate0 = {o["name"]: o for o in first["objects"]}["light_crate"]["x"]
    crate1 = {o["name"]: o for o in last["objects"]}["light_crate"]["x"]
    assert crate1 < crate0 - 3.0
    assert max(abs(s["avatar"]["x"] - first["avatar"]["x"]) for s in out["samples"]) < 0.01
