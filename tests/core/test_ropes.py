"""Accuracy and stability goals of the chain ropes at 60 Hz with the default parameters.

Scene (issue 3): avatar 5 kg, rope 0.05 kg (100:1), rope 6 m, released from rest at 60° from
the vertical. References are analytic (elliptic-integral period, Hooke's law), not the code.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.core.params import SPECS

G = 9.81


def swing(kind, seconds=10.0, params=None):
    world = scenes.pendulum(kind, params=params)
    xs, stretch = [], []
    for _ in range(int(seconds * world.params["physics.rate"])):
        world.step()
        xs.append(world.avatar.body.position.x - scenes.ANCHOR[0])
        stretch.append(world.rope.length / world.rope.rest_length - 1.0)
    return world, np.array(xs), np.array(stretch)


def test_defaults_are_the_issue_scene():
    assert SPECS["physics.rate"].default == 60
    assert SPECS["avatar.mass"].default == 5.0
    assert SPECS["rope.mass"].default == 0.05


def test_rigid_rope_pendulum_stretch_and_period():
    world, xs, stretch = swing("rigid")
    assert world.rope is not None and not world.pop_events()  # no fault, no release
    assert stretch.max() <= 0.005
    period = scenes.measured_period(xs, world.dt)
    exact = scenes.exact_period(6.0, G, 60.0)
    assert abs(period / exact - 1.0) <= 0.01
    # still swinging (not damped out): the last swing reaches most of the release amplitude
    assert np.abs(xs[-90:]).max() > 0.8 * 6.0 * math.sin(math.radians(60))


@pytest.mark.parametrize("stiffness", [SPECS["rope.stiffness"].min, 2.0e3, SPECS["rope.stiffness"].default,
                                       1.0e6, SPECS["rope.stiffness"].max])
def test_spring_rope_static_stretch_follows_hooke(stiffness):
    critical = 2.0 * math.sqrt(stiffness * 6.0 * 5.0)  # of the avatar bouncing on the rope
    world = scenes.hanging("spring", params={"rope.stiffness": stiffness, "rope.damping": critical})
    world.step(600)  # settle
    stretch = []
    for _ in range(120):
        world.step()
        stretch.append(world.rope.length - world.rope.rest_length)
    segments = world.rope.constraint_count
    expected = scenes.hooke_stretch(6.0, 5.0, 0.05, stiffness, G, segments)
    assert np.mean(stretch) == pytest.approx(expected, rel=0.02)
    assert world.rope.tension == pytest.approx(5.0 * G, rel=0.02)


def test_live_stiffness_change_applies_to_the_current_rope():
    world = scenes.hanging("spring", params={"rope.stiffness": 2000.0, "rope.damping": 400.0})
    world.step(400)
    soft = world.rope.length - world.rope.rest_length
    world.set_params({"rope.stiffness": 8000.0})
    world.step(400)
    stiff = world.rope.length - world.rope.rest_length
    assert stiff == pytest.approx(soft / 4.0, rel=0.03)


@pytest.mark.parametrize("kind", ["spring", "rigid"])
@pytest.mark.parametrize("avatar_mass", [0.05, 5.0, 50.0])  # mass ratios 1, 100 and 1000
def test_no_blow_up_at_the_top_of_the_stiffness_range(kind, avatar_mass):
    # mass ratios 1:1, 100:1 and 1000:1; the stiffest spring the table allows
    world, xs, stretch = swing(kind, seconds=5.0, params={"rope.stiffness": SPECS["rope.stiffness"].max,
                                                          "avatar.mass": avatar_mass})
    assert world.rope is not None, world.pop_events()
    assert np.all(np.isfinite(world.rope.points()))
    assert stretch.max() < 0.01
    assert world.energy() < 1.01 * (avatar_mass * G * (25.0 - 3.0) + 0.05 * G * 25.0) + 1.0


def test_explicit_reference_method_is_the_naive_one():
    """The prototype's explicit springs: fine when soft, exploding when stiff. The world notices
    the blow-up, removes the rope with a fault event and keeps the avatar finite."""
    # (explicit springs are stable only while the substep resolves them: 4 substeps here)
    soft, xs, _ = swing("spring", seconds=3.0, params={"rope.spring_method": "explicit", "rope.stiffness": 200.0,
                                                      "rope.damping": 0.2, "rope.segment_length": 1.0,
                                                      "physics.substeps": 4})
    assert soft.rope is not None
    stiff = scenes.pendulum("spring", params={"rope.spring_method": "explicit", "rope.stiffness": 1.0e6,
                                              "rope.damping": 0.0})
    stiff.step(300)
    kinds = [e["kind"] for e in stiff.pop_events()]
    assert "rope_fault" in kinds
    assert stiff.rope is None
    p = stiff.avatar.body.position
    assert math.isfinite(p.x) and math.isfinite(p.y)


@pytest.mark.parametrize("stiffness", [2.0e3, SPECS["rope.stiffness"].default, 1.0e6])
def test_a_hanging_rope_nudged_sideways_still_settles_on_hooke(stiffness):
    # The Hooke test above hangs the avatar exactly below the anchor. Nudged 1 mm sideways, the
    # rope must still come to rest on the same stretch and hold the avatar's whole weight (the
    # Gauss-Newton projection alone left it holding 0.85 of it at 2 substeps, 0.71 at 4, its
    # light points buzzing sideways).
    critical = 2.0 * math.sqrt(stiffness * 6.0 * 5.0)
    world = scenes.hanging("spring", params={"rope.stiffness": stiffness, "rope.damping": critical})
    body = world.avatar.body
    body.position = (body.position.x + 1e-3, body.position.y)
    world.step(600)
    stretch, tension = [], []
    for _ in range(120):
        world.step()
        stretch.append(world.rope.length - world.rope.rest_length)
        tension.append(world.rope.tension)
    expected = scenes.hooke_stretch(6.0, 5.0, 0.05, stiffness, G, world.rope.constraint_count)
    assert np.mean(stretch) == pytest.approx(expected, rel=0.01)
    assert np.mean(tension) == pytest.approx(5.0 * G, rel=0.01)
    assert np.abs(world.rope.points()[1:-1, 0] - world.rope.points()[0, 0]).max() < 2e-3


def test_a_hanging_rigid_rope_nudged_sideways_holds_the_weight():
    world = scenes.hanging("rigid")
    body = world.avatar.body
    body.position = (body.position.x + 1e-3, body.position.y)
    world.step(600)
    tension = []
    for _ in range(120):
        world.step()
        tension.append(world.rope.tension)
    assert np.mean(tension) == pytest.approx(5.0 * G, rel=0.01)
    assert max(tension) < 1.02 * 5.0 * G


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_rope_collides_with_blocks_and_never_enters_one(kind):
    # a peg right under the rope's swing path: the rope drapes over it
    peg = [(c, r) for c in range(42, 44) for r in range(40, 42)]  # x 21..22, y 20..21
    level = scenes.open_box(extra_solid=peg)
    world = scenes.pendulum(kind, length=6.0, angle_deg=80.0, level=level)
    blocks = [b for b in level.blocks if b.x0 >= 20.9 and b.x1 <= 22.1]
    assert blocks
    worst = 0.0
    for _ in range(240):
        world.step()
        pts = world.rope.points()[1:-1]
        for b in blocks:
            inside = (pts[:, 0] > b.x0) & (pts[:, 0] < b.x1) & (pts[:, 1] > b.y0) & (pts[:, 1] < b.y1)
            if inside.any():
                depth = np.minimum.reduce([pts[:, 0] - b.x0, b.x1 - pts[:, 0], pts[:, 1] - b.y0,
                                           b.y1 - pts[:, 1]])[inside]
                worst = max(worst, float(depth.max()))
    # centres may not go deeper than the contact slop; the shapes' surfaces stay outside
    assert worst < 0.01 + 1e-9, f"a rope point went {worst:.3f} m into a block"


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_reeling_adds_and_removes_points_at_the_avatar_end(kind):
    world = scenes.hanging(kind, length=4.0, params={"rope.reel_speed": 3.0})
    n0 = world.rope.body_count
    anchor_side = world.rope.points()[1].copy()
    world.set_input(0, 1)
    world.step(90)
    assert world.rope.body_count > n0
    assert np.allclose(world.rope.points()[1], anchor_side, atol=0.02)  # the anchor end did not move
    world.set_input(0, -1)
    world.step(240)
    assert world.rope.rest_length == pytest.approx(world.params["rope.min_length"])
    assert world.rope.body_count < n0
    seg = np.diff(world.rope.points(), axis=0)
    assert np.all(np.hypot(seg[:, 0], seg[:, 1]) < 1.6 * world.rope.spacing)


@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_release_and_refire_leave_nothing_behind(kind):
    world = scenes.hanging(kind)
    world.release()
    baseline = world.counts()
    for _ in range(5):
        assert world.attach(scenes.ANCHOR).ok
        world.set_input(0, 1)
        world.step(30)
        world.release()
        world.set_input(0, 0)
        assert world.counts() == baseline


# --- the swing keeps its energy (SHAKE for the straight rope, restore_swing for the chains) -----
def swing_energy(kind, seconds):
    world = scenes.pendulum(kind, params={"rope.damping": 0.0})
    scale = 5.0 * G * 6.0 * (1.0 - math.cos(math.radians(60.0)))
    e0 = world.energy()
    worst = 0.0
    for _ in range(int(seconds * world.params["physics.rate"])):
        world.step()
        worst = max(worst, abs(world.energy() - e0) / scale)
    assert world.rope is not None
    return worst


@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_an_undamped_swing_keeps_its_energy(kind):
    # The chains' closest-point projection without the swing restoration lost 10 % of this swing's
    # energy in 10 s at the defaults (44 % in 60 s, every model); now 0.25-0.34 %, without drift.
    assert swing_energy(kind, 10.0) < 0.01


def test_restore_swing_turns_the_chain_without_changing_a_length():
    from rope_sim.core.ropes.chain_solver import restore_swing

    rng = np.random.default_rng(3)
    n = 12
    start = 20 + 25j + np.concatenate(([0], np.cumsum(0.5 * np.exp(1j * (-1.2 + 0.1 * rng.standard_normal(n))))))
    z = (start - start[0]) * np.exp(0.01j) + start[0]  # the substep turned the chain by 0.01 rad
    m = np.concatenate(([0.0], np.full(n - 1, 0.01), [5.0]))
    h = 1 / 240
    v_free = (start - start[0]) * 1j * 0.012 / h  # what pymunk left: 0.012 rad of turn
    turned = restore_swing(z, start, v_free, m, h)
    assert np.abs(np.diff(turned)) == pytest.approx(np.abs(np.diff(z)), abs=1e-12)  # lengths kept
    assert turned[0] == z[0]  # the anchor stays

    def momentum(zz):  # SHAKE's discrete angular momentum about the anchor
        return float(np.sum(m * ((start - start[0]).conj() * (zz - start)).imag)) / h

    want = float(np.sum(m * ((start - start[0]).conj() * v_free).imag))
    assert momentum(turned) == pytest.approx(want, rel=1e-6)
    assert abs(momentum(z) - want) > 0.1 * abs(want)  # it did have something to restore


def test_shake_projection_keeps_the_tangential_step():
    # One segment, a fixed anchor: SHAKE moves the mass only along the segment's start direction,
    # so the step across it is kept exactly (the closest point shortens it: the swing's loss)
    from rope_sim.core.ropes.chain_solver import project

    start = np.array([0j, 6.0 * np.exp(-0.5j)])
    radial = start[1] / abs(start[1])
    pred = start.copy()
    pred[1] += 0.05 * 1j * radial  # a tangential step: the prediction left the circle
    w = np.array([0.0, 0.2])
    lam = np.zeros(1)
    z, _, _ = project(pred, w, np.array([6.0]), np.zeros(1), lam, 30, 1e-12, unilateral=True, z_start=start)
    assert abs(z[1]) == pytest.approx(6.0, abs=1e-10)
    step = (z[1] - start[1]) / radial
    assert step.imag == pytest.approx(0.05, abs=1e-12)  # tangential part unchanged
    closest = pred[1] / abs(pred[1]) * 6.0
    assert ((closest - start[1]) / radial).imag < 0.05 - 1e-6  # what the closest point does


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_a_chain_started_on_its_catenary_stays_on_it(kind):
    # Gauss-Newton passes each push along their own iterate's directions, so a converged pass is
    # not quite the closest point: a chain hung between two points crept 1.1e-4 m (7.6e-5 of the
    # sag) off its equilibrium before the near-static re-aim; now it stays within ~1e-6 of it.
    from rope_sim.bench import accuracy as A

    sim = A.build("catenary", kind, "ours", (60, 4, 30))
    n = len(sim.world.rope.rest)
    ref = A.discrete_catenary(A.ANCHOR, complex(*A.CATENARY_END), sim.world.rope.rest, A.MR / n,
                              2e4 if kind == "spring" else math.inf)
    chord = A.ANCHOR + (complex(*A.CATENARY_END) - A.ANCHOR) * np.linspace(0, 1, n + 1)
    sag = float(np.max(np.abs(ref - chord)))
    worst = 0.0
    for _ in range(120):
        sim.step()
        p = sim.points()
        worst = max(worst, float(np.max(np.abs(p - ref))) / sag)
    assert worst < 1e-5


def test_a_small_pass_budget_still_converges():
    # With 10 passes at 2 substeps per frame, Gauss-Newton alone left the rigid rope stretched by
    # 1.9 % (its linear convergence needs more); half the budget now goes to full Newton.
    world, xs, stretch = swing("rigid", seconds=4.0, params={"physics.substeps": 2, "physics.iterations": 10})
    assert world.rope is not None and not world.pop_events()
    assert stretch.max() < 1e-4


def _dense_newton_step(z, z_pred, w, rest, alpha_t, lam):
    """One full Newton step of the projection, from the (x, y, λ) KKT system solved densely."""
    n, m = len(rest), len(z)
    d = z[1:] - z[:-1]
    ln = np.abs(d)
    nv = d / ln
    free = w > 0
    mass = np.where(free, 1.0 / np.where(free, w, 1.0), 0.0)
    K = np.zeros((2 * m, 2 * m))
    J = np.zeros((n, 2 * m))
    g = mass * (z - z_pred)
    for s in range(n):
        nn = np.array([nv[s].real, nv[s].imag])
        P = lam[s] / ln[s] * (np.eye(2) - np.outer(nn, nn))
        a, b = 2 * s, 2 * s + 2
        K[a:a + 2, a:a + 2] += P
        K[b:b + 2, b:b + 2] += P
        K[a:a + 2, b:b + 2] -= P
        K[b:b + 2, a:a + 2] -= P
        J[s, a:a + 2], J[s, b:b + 2] = -nn, nn
        g[s] -= nv[s] * lam[s]
        g[s + 1] += nv[s] * lam[s]
    K += np.diag(np.repeat(mass, 2))
    for i in np.flatnonzero(~free):  # a fixed node does not move
        K[2 * i:2 * i + 2, :] = 0.0
        K[:, 2 * i:2 * i + 2] = 0.0
        K[2 * i:2 * i + 2, 2 * i:2 * i + 2] = np.eye(2)
        J[:, 2 * i:2 * i + 2] = 0.0
        g[i] = 0.0
    A = np.block([[K, J.T], [J, -np.diag(alpha_t)]])
    r = ln - rest - alpha_t * lam
    rhs = -np.concatenate((np.column_stack((g.real, g.imag)).ravel(), r))
    sol = np.linalg.solve(A, rhs)
    return z + sol[0:2 * m:2] + 1j * sol[1:2 * m:2], lam + sol[2 * m:]


@pytest.mark.parametrize("compliant", [False, True])
def test_full_newton_in_segment_space_is_the_kkt_newton_step(compliant):
    # The full Newton projection solves a 2n system in segment space (a transverse multiplier per
    # segment in place of the node coordinates); its step must be the one of the whole KKT system.
    from rope_sim.core.ropes.chain_solver import _kkt_newton

    rng = np.random.default_rng(7)
    n = 9
    z_pred = 3 + 2j + np.concatenate(([0], np.cumsum(0.4 * np.exp(1j * (-1.3 + 0.4 * rng.standard_normal(n))))))
    w = np.concatenate(([0.0], rng.uniform(50, 500, n - 1), [0.2]))
    rest = np.abs(np.diff(z_pred)) * 0.98
    alpha_t = np.full(n, 0.01 if compliant else 0.0)
    lam = rng.uniform(1e-4, 3e-3, n)  # in tension, as Gauss-Newton leaves it
    z = z_pred + 1e-3 * (rng.standard_normal(n + 1) + 1j * rng.standard_normal(n + 1))
    z[0] = z_pred[0]
    want_z, want_lam = _dense_newton_step(z, z_pred, w, rest, alpha_t, lam)
    got_lam = lam.copy()
    got_z, _, _ = _kkt_newton(z, z_pred, w, rest, alpha_t, got_lam, 1, 0.0, 0)
    assert np.abs(got_z - want_z).max() < 1e-12
    assert np.abs(got_lam - want_lam).max() < 1e-12 * np.abs(want_lam).max()
    assert np.abs(got_z - z).max() > 1e-4  # it did take a step


def test_full_newton_converges_with_a_compressed_segment():
    # A pushed segment (λ < 0) has negative geometric stiffness and can make the segment-space
    # system indefinite; the projection must still end on the lengths.
    from rope_sim.core.ropes.chain_solver import _kkt_newton

    n = 6
    z_pred = np.concatenate(([0j], np.cumsum(np.full(n, 0.5 * np.exp(-0.3j)))))
    z_pred[3] += 0.3j  # a kink that squeezes its neighbours
    w = np.concatenate(([0.0], np.full(n - 1, 1000.0), [0.2]))
    rest = np.full(n, 0.5)
    lam = np.array([1e-3, 1e-3, -5e-2, -5e-2, 1e-3, 1e-3])
    z, _, passes = _kkt_newton(z_pred.copy(), z_pred, w, rest, np.zeros(n), lam, 30, 1e-10, 0)
    assert np.abs(np.abs(np.diff(z)) - rest).max() < 1e-10
    assert passes < 30 and np.isfinite(z).all()


def test_a_hard_run_hands_over_to_full_newton_sooner(monkeypatch):
    # 100 points on 10 m: Gauss-Newton runs out of its 12 passes in most substeps. After three
    # such projections in a row it gets 4 before full Newton takes over: fewer passes in all,
    # the same rope (both converge to the same tolerance).
    from rope_sim.core.ropes import chain_solver, substep_kernels
    from rope_sim.core.ropes.base import RopeOptions

    def run(adaptive):
        calls = {"gn": 0, "passes": 0}
        orig = chain_solver.project_chain  # (the chain rope's projection: Gauss-Newton, then full Newton)
        orig_substep = substep_kernels.chain_substep
        orig_mirrored = substep_kernels.mirrored_substep

        def counted(*a, **k):
            out = orig(*a, **k)
            calls["gn"] += 1
            calls["passes"] += out[1]
            return out

        def counted_substep(*a):  # (the common substep's projection, in its compiled call)
            out = orig_substep(*a)
            calls["gn"] += 1
            calls["passes"] += out[3]
            return out

        def counted_mirrored(*a):  # (the same, reading the bodies' state itself)
            out = orig_mirrored(*a)
            calls["gn"] += 1
            calls["passes"] += out[2]
            return out

        monkeypatch.setattr(chain_solver, "project_chain", counted)
        monkeypatch.setattr(substep_kernels, "chain_substep", counted_substep)
        monkeypatch.setattr(substep_kernels, "mirrored_substep", counted_mirrored)
        world = scenes.pendulum("spring", 10.0, 60.0, {"rope.segment_length": 0.1})
        world.rope.ctx.options = RopeOptions(adaptive_share=adaptive)
        stretch = 0.0
        for _ in range(90):
            world.step()
            stretch = max(stretch, world.rope.length / world.rope.rest_length - 1.0)
        p = world.rope.points()
        monkeypatch.setattr(chain_solver, "project_chain", orig)
        monkeypatch.setattr(substep_kernels, "chain_substep", orig_substep)
        monkeypatch.setattr(substep_kernels, "mirrored_substep", orig_mirrored)
        return calls, p, stretch, world.rope._gn_passes

    fixed, p0, s0, share0 = run(False)
    adaptive, p1, s1, _ = run(True)
    assert share0 == chain_solver.GAUSS_NEWTON_PASSES
    assert adaptive["gn"] == fixed["gn"]  # the same substeps
    assert adaptive["passes"] < 0.8 * fixed["passes"]
    # the avatar end: the interior points of this fast, fine chain are sensitive to rounding at the
    # 1e-3 m level after 90 frames (the fixed run alone moved 0.9e-3 to 1e-2 m there when its
    # avatar started 1e-13 m aside), the end 2e-4 to 6e-4 m
    assert np.abs(p1[-1] - p0[-1]).max() < 1e-3
    assert abs(s1 - s0) < 1e-4


def test_a_projection_converged_on_its_last_pass_keeps_the_swing():
    # At 1/60 s substeps and 10 passes, 1.7 % of the projections converged on their last pass; they
    # were counted as unconverged, and each paused the swing restoration for 30 substeps: the
    # swing lost energy and its period came out 1.1 % short (2e-4 once they count as converged).
    from rope_sim.bench import accuracy as A

    world, xs, _ = swing("rigid", seconds=12.0, params={"physics.substeps": 1, "physics.iterations": 10,
                                                        "rope.damping": 0.0})
    period = scenes.measured_period(xs, world.dt)
    assert abs(period / A.pendulum_reference("rigid", len(world.rope.rest)) - 1.0) < 1e-3


def test_a_fast_fine_chain_takes_more_substeps_and_stays_stable():
    # 200 points on 10 m at 30 Hz: at the bottom of the swing the points move ~2.7-3.3 spacings
    # a substep at the default 2 substeps, where Newton stalled in the push-out rounds against the
    # ceiling and the rope stored 0.2-0.5 of the swing's energy in stretch for a frame, or blew
    # up. The chain asks for enough substeps that no point moves more than one spacing.
    from rope_sim.bench import stability

    cell = {**stability.DEFAULT, "rate": 30, "segments": 200}
    sim = stability.build("spring", cell)
    world = sim.world
    rope = world.rope
    assert rope.substeps_needed(1 / 30) == 1  # at rest
    e0 = sim.energy()
    scale = 5.0 * G * 10.0 * 0.5
    worst, most = 0.0, 1
    for _ in range(150):
        world.step()
        worst = max(worst, (sim.energy() - e0) / scale)
        most = max(most, world.rope.substeps_needed(1 / 30))
    assert worst < 0.02
    assert world.rope.length < 1.01 * world.rope.rest_length
    assert most > world.params["physics.substeps"]


def test_a_stalled_projection_is_solved_again_from_the_other_gauss_newton_share():
    # A substep recorded in the stress cell spring 1000:1, EA 2e4, 60 Hz, 40 segments: full Newton
    # from the 12-pass Gauss-Newton iterate stalls (its line search finds no step) and left a
    # segment 3.6 % long, 2.8 % of the swing's energy for that substep; from the 4-pass iterate it
    # converges. Which substep hits such a state depends on rounding (the cell gained 2.9 % on
    # one OpenBLAS kernel and 0.3 % on another).
    from pathlib import Path

    from rope_sim.bench import stability
    from rope_sim.core.ropes import chain_solver

    data = np.load(Path(__file__).resolve().parents[1] / "data" / "stalled_projection.npz")
    xp, w = data["xp"], data["w"]
    world = stability.build("spring", {**stability.DEFAULT, "ratio": 1000}).world
    rope = world.rope
    h = world.dt / world.params["physics.substeps"]
    assert np.array_equal(w, rope._weights())
    alpha_t = rope.rest / rope._stiffness / (h * h)
    iterations = world.params["physics.iterations"]
    tol = 1e-6 * rope.spacing

    def residual(z, lam):
        return float(np.abs(np.abs(np.diff(z)) - rope.rest - alpha_t * lam).max())

    lam = np.zeros_like(rope.rest)  # the stall itself, or this test tests nothing
    z, _, passes = chain_solver.project_closest(xp, w, rope.rest, alpha_t, lam, iterations, tol)
    assert passes == iterations and residual(z, lam) > 1e3 * tol
    xn, lam = rope._project(xp, w, alpha_t, h, np.zeros_like(xp), 0.0)
    assert rope._converged
    assert residual(xn, lam) < tol


def test_the_stress_cell_that_depended_on_the_machine_keeps_its_energy():
    # The same cell over the grid's 5 s with the grid's own measure (energy from positions alone):
    # stable with the issue's margin, half the grid's threshold.
    from rope_sim.bench import stability

    r = stability.run_cell("spring", {**stability.DEFAULT, "ratio": 1000}, stability.SECONDS)
    assert r["mark"] == "stable", r["why"]
    assert r["energy_growth"] <= stability.GROWTH_LIMIT / 2


def test_push_out_with_kept_candidate_blocks_matches_a_fresh_search():
    # BlockSet keeps the blocks near the points while the points stay in a box 1 m larger than
    # theirs; a rope wandering over a field of blocks must get exactly what a fresh search gives.
    from rope_sim.core.level import Block
    from rope_sim.core.ropes.contact import BlockSet

    rng = np.random.default_rng(7)
    blocks = [Block(x, y, x + 0.5, y + 0.5) for x in np.arange(0.0, 20.0, 1.5) for y in np.arange(0.0, 10.0, 1.5)]
    kept = BlockSet(blocks)
    radius = np.full(30, 0.05)
    radius[-1] = 0.3
    movable = np.ones(30, dtype=bool)
    movable[0] = False
    z = 2.0 + 2.0j + np.cumsum(rng.normal(0, 0.1, 30) + 1j * rng.normal(0, 0.1, 30))
    moved = 0
    for _ in range(400):
        z = z + 0.05 * (rng.normal(size=30) + 1j * rng.normal(size=30)) + 0.03
        a, ta = kept.push_out(z, radius, movable)
        b, tb = BlockSet(blocks).push_out(z, radius, movable)
        assert ta == tb
        np.testing.assert_array_equal(a, b)
        moved += ta
        z = a
    assert moved > 50  # the walk did run into blocks
