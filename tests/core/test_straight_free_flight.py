"""The straight rope's free flight: integrated, not projected (core/ropes/elastic_kernels.py).

A taut straight rope in the air is an elastic pendulum; the rope follows it in RK4 micro-steps.
References: the same pendulum integrated by scipy (DOP853 to 1e-12), the mechanical energy of an
undamped swing, and the catch and event rules of elastic_kernels.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rope_sim import scenes
from rope_sim.core.ropes import elastic_kernels as ek
from rope_sim.core.level import Level
from rope_sim.core.ropes.base import RopeOptions
from rope_sim.core.world import World

L, M, G = 6.0, 5.0, 9.81


def _pendulum(stiffness: float, substeps: int = 4, free_flight: bool = True, angle: float = 60.0, damping=0.0):
    w = scenes.pendulum("straight", L, angle, {"rope.stiffness": stiffness, "rope.damping": damping,
                                               "avatar.mass": M, "physics.substeps": substeps})
    w.rope.ctx.options = RopeOptions(free_flight=free_flight)
    return w


def _reference(p0, stiffness: float, seconds: float):
    """The elastic pendulum (one-sided spring EA / L from the anchor) from p0 at rest, by scipy."""
    k = stiffness / L

    def f(t, s):
        x, y, vx, vy = s
        r = math.hypot(x, y)
        a = -k * max(r - L, 0.0) / (M * r)
        return (vx, vy, a * x, a * y - G)

    return solve_ivp(f, (0.0, seconds), [p0[0], p0[1], 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-13,
                     dense_output=True)


def _max_deviation(world, seconds: float, stiffness: float) -> float:
    ax, ay = scenes.ANCHOR
    b = world.avatar.body
    sol = _reference((b.position.x - ax, b.position.y - ay), stiffness, seconds)
    worst = 0.0
    for f in range(1, int(seconds * 60) + 1):
        world.step()
        x, y = sol.sol(f / 60.0)[:2]
        worst = max(worst, math.hypot(b.position.x - ax - x, b.position.y - ay - y))
    return worst


@pytest.mark.parametrize("stiffness", [2e4, 1e8])
def test_a_swing_in_the_air_follows_the_elastic_pendulum(stiffness):
    # 3 s of a 60° swing at 60 Hz x 4: within a micrometre of the exact motion, where the
    # projection (implicit in the stiff axis, O(h²) in the swing) is centimetres off.
    flown = _max_deviation(_pendulum(stiffness), 3.0, stiffness)
    projected = _max_deviation(_pendulum(stiffness, free_flight=False), 3.0, stiffness)
    assert flown < 1e-6
    assert projected > 1e-3


def test_an_undamped_swing_keeps_its_energy():
    # The default EA (2e4 N), no damping, 20 s at 60 Hz x 4: kinetic, gravitational and elastic
    # energy together stay within 1e-6 of the swing's energy M g L (1 - cos 60°).
    w = _pendulum(2e4)
    b, rope = w.avatar.body, w.rope
    y_anchor = scenes.ANCHOR[1]

    def energy():
        v2 = b.velocity.x ** 2 + b.velocity.y ** 2
        return 0.5 * M * v2 + M * G * (b.position.y - y_anchor) + rope.energy(G)

    e0 = energy()
    worst = 0.0
    for _ in range(20 * 60):
        w.step()
        worst = max(worst, abs(energy() - e0))
    assert worst / (M * G * L * 0.5) < 1e-6
    assert rope.passes == ek.micro_steps(1 / M, L, 2e4, 0.0, 1 / 240)  # it flew


def test_a_slack_rope_snapping_taut_is_caught_not_bounced():
    # The avatar falls 1 m straight down onto a stiff rope (EA 1e8, no damping): the catch takes
    # its speed (4.4 m/s), it does not throw the avatar back up, and the rope holds its length.
    ax, ay = scenes.ANCHOR
    w = scenes.pendulum("straight", L, 0.0, {"rope.stiffness": 1e8, "rope.damping": 0.0, "avatar.mass": M})
    b = w.avatar.body
    b.position = (ax, ay - L + 1.0)  # 1 m of slack
    w.rope._a0 = complex(ax, ay - L + 1.0)
    ys, vs = [], []
    for _ in range(90):
        w.step()
        ys.append(b.position.y)
        vs.append(b.velocity.y)
    caught = next(i for i, y in enumerate(ys) if y <= ay - L)  # the first frame at full length
    assert min(vs[:caught]) < -4.0  # it fell freely
    assert max(vs[caught:]) < 0.05  # and was not thrown back up
    assert max(abs(y - (ay - L)) for y in ys[caught:]) < 1e-4


def test_wraps_and_unwraps_keep_the_energy():
    # The peg pendulum (scenes.peg_pendulum, EA 1e8, no damping, 60 Hz x 2): its swing wraps the
    # peg, swings up, unwraps and swings back. Located inside the integration, neither event
    # moves the energy by more than 1e-5 of the swing's (the frames' ends as the avatar holds
    # them: the flight's positions and velocities are at the same time).
    w = scenes.peg_pendulum("straight", L, -50.0, {"rope.stiffness": 1e8, "rope.damping": 0.0,
                                                    "avatar.mass": M, "physics.substeps": 2})
    b, rope = w.avatar.body, w.rope
    y0 = b.position.y
    scale = M * G * L * (1 - math.cos(math.radians(50.0)))
    worst = 0.0
    for _ in range(8 * 60):
        w.step()
        e = 0.5 * M * (b.velocity.x ** 2 + b.velocity.y ** 2) + M * G * (b.position.y - y0) + rope.energy(G)
        worst = max(worst, abs(e) / scale)
    assert rope.wraps >= 2 and rope.unwraps >= 1
    assert worst < 1e-5


def test_a_wrap_spreads_the_stretch_over_the_whole_rope():
    # The rope slides freely round its pivots, so it stretches evenly along its whole length: the
    # tension is EA times the whole rope's strain, and a wrap or an unwrap moves neither the
    # tension nor the energy. The peg pendulum at the default EA (2e4 N), undamped, 60 Hz x 2.
    # (When a wrap gave the moving segment alone the stretch, the tension read EA / its own rest
    # length and the wraps added 9e-4 and 4.5e-3 of the swing's energy.)
    ea = 2e4
    w = scenes.peg_pendulum("straight", L, -50.0, {"rope.stiffness": ea, "rope.damping": 0.0,
                                                    "avatar.mass": M, "physics.substeps": 2})
    b, rope = w.avatar.body, w.rope
    y0 = b.position.y
    scale = M * G * L * (1 - math.cos(math.radians(50.0)))

    def energy():
        return (0.5 * M * (b.velocity.x ** 2 + b.velocity.y ** 2) + M * G * (b.position.y - y0)
                + rope.energy(G)) / scale

    events, e = (0, 0), energy()
    jumps, strain_errors = [], []
    for _ in range(8 * 60):
        w.step()
        e_now, now = energy(), (rope.wraps, rope.unwraps)
        if now != events:
            jumps.append(abs(e_now - e))
        if rope.pivots and rope.tension > 1.0:
            strain = rope.length / rope.rest_length - 1.0
            strain_errors.append(abs(rope.tension / (ea * strain) - 1.0))
        events, e = now, e_now
    assert rope.wraps >= 2 and rope.unwraps >= 1
    assert len(jumps) >= 3 and max(jumps) < 1e-5
    assert len(strain_errors) > 60 and max(strain_errors) < 1e-6


def test_micro_steps_follow_the_vibration_and_give_up_where_it_is_too_fast():
    # ω·d <= MICRO_OMEGA_H for the axial ω = sqrt(EA / (rest · m)) (or c / m, the damper's rate,
    # when larger); more than MAX_MICRO: 0 (project).
    h = 1 / 240
    n = ek.micro_steps(1 / M, L, 1e8, 0.0, h)
    omega = math.sqrt(1e8 / L / M)
    assert omega * h / n <= ek.MICRO_OMEGA_H < omega * h / (n - 1)
    assert ek.micro_steps(1 / M, L, 2e4, 2e4, h) == math.ceil(2e4 / L / M * h / ek.MICRO_OMEGA_H)
    assert ek.micro_steps(1 / M, 0.05, 1e8, 0.0, h) == 0  # too stiff: project
    for bad in (0.0, -1.0, math.nan):
        assert ek.micro_steps(1 / M, bad, 1e8, 0.0, h) == 0
        assert ek.micro_steps(1 / M, L, bad, 0.0, h) == 0


def test_a_segment_too_stiff_to_follow_is_projected():
    # 6 m of EA 1e8 N under a 0.05 kg avatar at 60 Hz x 2 needs 1 522 micro-steps a substep (more
    # than MAX_MICRO): it projects, a few passes a substep, and still holds its length.
    w = scenes.pendulum("straight", L, 40.0, {"rope.stiffness": 1e8, "avatar.mass": 0.05, "physics.substeps": 2})
    assert ek.micro_steps(1 / 0.05, L, 1e8, 200.0, 1 / 120) == 0
    lengths = []
    for _ in range(120):
        w.step()
        lengths.append(w.rope.length)
        assert w.rope.passes < 10
    assert np.max(np.abs(np.array(lengths) / L - 1.0)) < 1e-6


def test_a_rope_fired_at_an_avatar_flying_away_catches_it():
    # Fired straight up while falling at 12 m/s (EA 1e8 and the default 2e4 N, default damping):
    # the rope starts on its rest length with the avatar moving outwards, which is a catch. The
    # avatar is not thrown back up at the speed it fell (it was, before the catch counted it).
    for stiffness in (1e8, 2e4):
        w = World(scenes.open_box(), {"rope.type": "straight", "rope.stiffness": stiffness}, (20.0, 21.0))
        b = w.avatar.body
        b.velocity = (3.0, -12.0)
        w.set_input(0.0, 1.0)
        res = w.fire()
        assert res.ok, res.reason
        w.set_input(0.0, 0.0)
        ups = []
        for _ in range(40):
            w.step()
            ups.append(b.velocity.y)
        assert max(ups) < 1.0, (stiffness, max(ups))


def test_a_live_stiffness_change_does_not_launch_the_avatar():
    # Hanging at rest on the default rope (stretched 1.5 cm), the stiffness set to 1e8 N: the
    # next substep is projected, so the old stretch is not released as elastic energy at the new
    # EA (a flight of it would throw the 5 kg avatar up at some 27 m/s).
    w = scenes.hanging("straight", L, {"avatar.mass": M})
    w.step(240)
    b = w.avatar.body
    w.set_params({"rope.stiffness": 1e8})
    top = 0.0
    for _ in range(120):
        w.step()
        top = max(top, math.hypot(*b.velocity))
    assert top < 3.0


def test_an_avatar_pressed_against_a_wall_is_projected_and_holds_its_weight():
    # The avatar hangs against a wall's face (the rope's line passes through it): with a block
    # within its reach the substep is projected, so the tension is its weight, not the stretch of
    # a flight the push-out then shortened.
    lv = scenes.open_box()
    g = lv.solid.copy()
    g[20:50, 41] = True  # a wall x 20.5 .. 21, y 10 .. the ceiling
    level = Level.from_grid(g, lv.tile_size, lv.spawn)
    w = World(level, {"rope.type": "straight", "rope.stiffness": 1e8}, (20.15, 19.0))
    assert w.attach((20.4, 25.0)).ok
    w.step(300)
    tensions = []
    for _ in range(60):
        w.step()
        tensions.append(w.rope.tension)
    weight = w.avatar.body.mass * G
    assert np.max(np.abs(np.array(tensions) / weight - 1.0)) < 0.01
