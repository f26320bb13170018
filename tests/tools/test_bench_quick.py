"""The benchmarks' quick run (python -m rope_sim.bench all --quick) and the references it uses.

No wall-clock assertions: speed is only ever reported, as ratios.
"""
from __future__ import annotations

import csv
import math
import subprocess

from pathlib import Path

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.bench import accuracy, baselines, energy, main, report, speed_sim

REPO = Path(__file__).resolve().parents[2]


# --- the references are right on their own -----------------------------------------------------
def test_axial_fundamental_matches_closed_form_for_equal_masses():
    # N equal masses m on N springs k, top fixed: ω_1 = 2·sqrt(k/m)·sin(π / (2(2N + 1)))
    n, m, ea, rest = 12, 0.3, 500.0, 0.5
    f = accuracy.axial_fundamental(np.full(n, rest), m, m, ea)
    k = ea / rest
    expect = 2 * math.sqrt(k / m) * math.sin(math.pi / (2 * (2 * n + 1))) / (2 * math.pi)
    assert f == pytest.approx(expect, rel=1e-12)


def test_discrete_catenary_is_in_force_balance():
    rest = np.full(20, 0.3)
    a, b = 0j, 4.0 - 1.0j
    m, g = 0.01, 9.81
    z = accuracy.discrete_catenary(a, b, rest, m, stiffness=50.0, gravity=g)
    assert abs(z[-1] - b) < 1e-9
    d = np.diff(z)
    t = 50.0 * (np.abs(d) / rest - 1)  # EA · strain
    f = t * d / np.abs(d)  # force of each segment on its upper node, pulling down the chain
    net = f[1:] - f[:-1] - 1j * m * g  # on each interior node
    assert np.max(np.abs(net)) < 1e-9
    assert np.all(t > 0)


def test_hooke_positions_agree_with_scenes_hooke_stretch():
    y = accuracy.hooke_positions(6.0, 24, 5.0, 0.05, 2e4)
    assert -y[-1] - 6.0 == pytest.approx(scenes.hooke_stretch(6.0, 5.0, 0.05, 2e4, 9.81, 24), rel=1e-12)


@pytest.mark.parametrize("engine", ["ours", "seed-straight"])
def test_wrap_case_measures_against_the_release_height(engine):
    # The reference is where the avatar was let go (25 - 6·cos 50° m), not where it is after the
    # first frame: by then it has dropped 1.2 mm at 60 Hz x 2 substeps (0.8-1.6 mm at 60 Hz),
    # which the case's error used to count as if the swing had lost it.
    sim = accuracy.build("wrap", "straight", engine, (60, 2, 10))
    probe = accuracy._Probe("wrap", "straight", sim)
    release = scenes.ANCHOR[1] - 6.0 * math.cos(math.radians(50.0))
    assert probe.y_release == pytest.approx(release, abs=1e-9)
    sim.step()
    probe(sim, 0)
    assert release - probe.y[0] > 5e-4  # after one frame it is already lower


def test_pareto_front_and_comparison():
    costs = [1, 2, 3, 4, 10]
    errs = [1e-1, 1e-2, 5e-2, 1e-3, math.inf]
    assert report.pareto(costs, errs) == [0, 1, 3]
    ours = ([1, 10], [1e-3, 1e-5])
    base = ([1, 10], [1e-1, 1e-3])
    c = report.compare_fronts(ours, base)
    assert c["err_ratio"] == pytest.approx(1e-2)
    assert c["cost_ratio"] == pytest.approx(0.1)  # our 1e-3 at cost 1, theirs at cost 10
    apart = report.compare_fronts(([100, 200], [1e-3, 1e-4]), ([1, 2], [1.0, 0.5]))
    assert not math.isfinite(apart["err_ratio"]) and "do not overlap" in apart["note"]


def test_budget_ratio_counts_exploded_runs_and_credits_cheap_baselines():
    ours = ([0.01, 0.1], [1e-3, 1e-5])
    # a baseline that blows up at our costs and is finite only far above them: ratio 0 where
    # it was run (0.05 s/s), nothing judged at 0.01 s/s (no run that cheap)
    r = report.budget_ratios(ours, ([0.05, 3.0], [math.inf, 1e-6]))
    assert r["budget_points"] == 1 and r["budget_exploded"] == 1 and r["budget_ratio_max"] == 0.0
    # a cheaper baseline is credited with its best run at every one of our costs
    r = report.budget_ratios(ours, ([0.001, 0.002], [1e-2, 1e-4]))
    assert r["budget_points"] == 2
    assert r["budget_ratio_min"] == pytest.approx(1e-5 / 1e-4)
    assert r["budget_ratio_max"] == pytest.approx(1e-3 / 1e-4)
    # no baseline run as cheap as any of ours: nothing to judge
    r = report.budget_ratios(ours, ([0.5], [1e-9]))
    assert r["budget_points"] == 0 and math.isnan(r["budget_ratio"])


# --- the elastic pendulum (the straight ropes' own reference) ------------------------------------
def _verlet_pendulum(length, mass, stiffness, angle_deg, seconds, h):
    """An independent elastic pendulum: velocity Verlet at a small fixed step, crossings interpolated."""
    k, g = stiffness / length, 9.81
    th = math.radians(angle_deg)
    p = np.array([length * math.sin(th), -length * math.cos(th)])
    v = np.zeros(2)

    def acc(p):
        r = math.hypot(*p)
        return -k * (r - length) / (mass * r) * p + np.array([0.0, -g])

    a = acc(p)
    crossings, strains = [], []
    for i in range(int(round(seconds / h))):
        x0 = p[0]
        v += 0.5 * h * a
        p = p + h * v
        a = acc(p)
        v += 0.5 * h * a
        if x0 > 0 >= p[0]:
            crossings.append((i + x0 / (x0 - p[0])) * h)
        strains.append(math.hypot(*p) / length - 1.0)
    return float(np.mean(np.diff(crossings))), np.array(strains)


def test_elastic_pendulum_matches_an_independent_integration():
    # soft enough that the elasticity shows (strain ~2e-2, period +1 % over the rigid pendulum)
    length, mass, ea, seconds, h = 2.0, 1.0, 2000.0, 6.0, 2e-5
    period, strain = accuracy.elastic_pendulum(length, mass, ea, 60.0, seconds)
    ref_period, ref_strain = _verlet_pendulum(length, mass, ea, 60.0, seconds, h)
    assert period == pytest.approx(ref_period, rel=1e-6)
    t = h * np.arange(1, len(ref_strain) + 1)
    assert np.max(np.abs(strain(t) - ref_strain)) < 1e-5 * np.max(np.abs(ref_strain))
    rigid = scenes.exact_period(length, 9.81, 60.0)
    assert period / rigid - 1 > 5e-3  # the reference is not the rigid pendulum's


def test_elastic_pendulum_tends_to_the_rigid_one():
    period, strain = accuracy.elastic_pendulum(1.0, 1.0, 1e7, 60.0, 5.0)
    rigid = scenes.exact_period(1.0, 9.81, 60.0)
    assert abs(period / rigid - 1) < 1e-5
    # at the bottom the tension is m g (3 − 2 cos 60°) = 2 m g: strain 2 m g / EA, about which
    # the radial mode the release at rest length excites (±m g cos 60° / EA, 2 ms) averages out
    t = rigid / 4 + np.linspace(-0.02, 0.02, 4001)
    assert np.mean(strain(t)) == pytest.approx(2 * 9.81 / 1e7, rel=0.03)
    assert np.ptp(strain(t)) > 0.8e-6  # the radial mode is there: the reference integrates it


# --- the position-only energy -----------------------------------------------------------------
def _circle(t, r=1.5, w=2.0, c=3.0 + 4.0j):
    return c + r * np.exp(1j * w * t)


@pytest.mark.parametrize("split", [1.0, 0.6])
def test_position_energy_of_uniform_circular_motion_is_exact_to_second_order(split):
    # a mass on a spring of rest 1.2 m from a fixed centre, circling at r = 1.5 m, ω = 2 rad/s:
    # E = ½ m r²ω² + m g y + ½ EA/l (r − l)² exactly; the estimate from positions h1 before and
    # h2 after must converge to it as h² (also with h1 ≠ h2)
    m, r, w, c, ea, rest, t = 0.7, 1.5, 2.0, 3.0 + 4.0j, 50.0, 1.2, 0.3
    exact = 0.5 * m * (r * w) ** 2 + m * 9.81 * _circle(t).imag + 0.5 * ea / rest * (r - rest) ** 2
    errs = []
    for h in (1e-2, 5e-3, 2.5e-3):
        h1, h2 = h, h * split
        pts = [np.array([c, _circle(s)]) for s in (t - h1, t, t + h2)]
        e = energy.position_energy(*pts, h1, h2, [m], [rest], ea)
        errs.append(abs(e - exact))
    assert errs[0] < 1e-4 * exact
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)
    assert errs[1] / errs[2] == pytest.approx(4.0, rel=0.05)


def test_position_energy_of_an_inextensible_model_has_no_elastic_term():
    pts = [np.array([0j, 1.0 + 0j])] * 3  # at rest, 1 m right of the anchor, "stretched" by 0.5 m
    assert energy.position_energy(*pts, 0.01, 0.01, [2.0], [0.5], math.inf) == pytest.approx(0.0, abs=1e-12)
    assert energy.position_energy(*pts, 0.01, 0.01, [2.0], [0.5], 10.0) == pytest.approx(0.5 * 10 / 0.5 * 0.25)


@pytest.mark.parametrize("engine", ["ours", "pymunk-pin"])
def test_energy_case_is_sampled_from_positions_and_released_at_rest(engine):
    sim = accuracy.build("energy", "rigid", engine, (60, 2, 10))
    probe = accuracy._Probe("energy", "rigid", sim, every=6)
    z = sim.points()
    masses, _, _ = sim.energy_model()
    assert probe.e0 == pytest.approx(float(np.sum(np.asarray(masses) * 9.81 * z[1:].imag)), rel=1e-12)
    report.timed_run(sim, 0.5, probe)
    assert len(probe.energy) == 5  # frames 0, 6, 12, 18, 24 of 30
    assert all(math.isfinite(e) for e in probe.energy)


def test_energy_samples_of_a_known_trajectory_are_exact_to_second_order():
    # a fake engine whose single point circles the anchor (no gravity term: y is exact anyway):
    # the probe's samples, through the runner's substep hooks, give the energy to O(h²)
    class Circling:
        def __init__(self, substeps):
            self.dt, self.n, self.t = 1 / 60, substeps, 0.0

        def points(self):
            return np.array([0j, 2.0 * np.exp(1j * 3.0 * self.t)])

        def energy_model(self):
            return [1.0], [2.0], math.inf

        def step(self, hook=None):
            h = self.dt / self.n
            if hook:
                hook(0, 0.0)
            for k in range(self.n):
                self.t += h
                if hook:
                    hook(k + 1, h)

        def check(self):
            return None

    errs = []
    for n in (2, 4):
        sim = Circling(n)
        probe = accuracy._Probe("energy", "rigid", sim, every=6)
        report.timed_run(sim, 1.0, probe)
        exact_ke = 0.5 * (2.0 * 3.0) ** 2
        e = np.array(probe.energy) - 9.81 * np.array([2.0 * math.sin(3.0 * (f + 1) / 60) for f in range(0, 60, 6)])
        assert len(e) == 10
        errs.append(np.max(np.abs(e - exact_ke)))
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.02)


def test_explicit_baseline_is_our_core_with_the_seed_force_law_in_the_same_bare_loop():
    sim = accuracy.build("energy", "spring", "explicit", (240, 4, 10))
    assert isinstance(sim, baselines.CoreSim) and sim.bare
    assert sim.world.params["rope.spring_method"] == "explicit"
    ours = accuracy.build("energy", "spring", "ours", (240, 4, 10))
    assert ours.bare and ours.world.params["rope.spring_method"] != "explicit"


def test_bare_core_sim_steps_the_same_physics_as_the_world():
    a = baselines.CoreSim(scenes.pendulum("rigid", 6.0, 60.0))
    b = baselines.CoreSim(scenes.pendulum("rigid", 6.0, 60.0), bare=True)
    for _ in range(30):
        a.step()
        b.step()
    assert np.array_equal(a.points(), b.points())
    assert b.world.steps == 30 and b.world.t == pytest.approx(0.5)


def test_speed_room_level_has_the_slab_over_the_spawn(tmp_path):
    from rope_sim.core.level import load_level

    path = tmp_path / "room.tmx"
    path.write_text(speed_sim.level_xml())
    level = load_level(path)
    assert level.spawn[0] == pytest.approx(8.0, abs=0.01)
    assert level.solid[speed_sim.HOOK_ROW, 25] and not level.solid[speed_sim.HOOK_ROW - 1, 25]
    high = load_level_text(tmp_path, speed_sim.level_xml(speed_sim.HOOK_ROW_FINE))
    assert high.solid[speed_sim.HOOK_ROW_FINE, 25] and not high.solid[speed_sim.HOOK_ROW_FINE - 1, 25]


def load_level_text(folder, text):
    from rope_sim.core.level import load_level

    path = folder / "level.tmx"
    path.write_text(text)
    return load_level(path)


# --- the quick run ------------------------------------------------------------------------------
def _git_status(path: str) -> str:
    return subprocess.run(["git", "status", "--porcelain", path], cwd=REPO, capture_output=True, text=True,
                          check=True).stdout


@pytest.mark.slow
@pytest.mark.ros
def test_quick_run_writes_results_outside_the_committed_ones_and_holds_the_invariants(
        ros_domain_id, monkeypatch, capsys):
    # the default output of --quick: artifacts/bench-quick (git-ignored); bench/results untouched
    monkeypatch.setenv("ROPE_SIM_BENCH_ROS_DOMAIN", str(ros_domain_id))
    before = _git_status("bench/results")
    out = REPO / "artifacts" / "bench-quick"
    rc = main(["all", "--quick", "--quiet"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert _git_status("bench/results") == before
    assert not (REPO / "bench" / "results" / "summary_quick.md").exists()
    for name in ("accuracy.csv", "accuracy_compare.csv", "stability.csv", "scaling.csv", "summary_quick.md",
                 "accuracy_period.png", "speed.csv", "speed.png", "speed.md"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader(open(out / "accuracy.csv")))
    ours = [r for r in rows if r["engine"] == "ours"
            and (int(r["rate"]), int(r["substeps"]), int(r["iterations"])) == accuracy.DEFAULT_SETTINGS]
    period = {r["model"]: float(r["error"]) for r in ours if r["case"] == "period"}
    assert set(period) == {"spring", "rigid", "straight"}
    assert all(v <= 0.01 for v in period.values()), period
    stretch = [float(r["error"]) for r in ours if r["case"] == "stretch" and r["model"] == "rigid"]
    assert stretch and stretch[0] <= 0.005
    st = list(csv.DictReader(open(out / "stability.csv")))
    default = [r for r in st if r["engine"] in ("spring", "rigid", "straight") and r["ratio"] == "100"
               and float(r["stiffness"]) == 2e4 and r["rate"] == "60" and r["segments"] == "40"]
    assert len(default) == 3 and all(r["mark"] != "exploded" for r in default), default
    sp = list(csv.DictReader(open(out / "speed.csv")))
    parts = {r["part"] for r in sp}
    assert parts == {"demos", "chains", "resting", "startup", "sim"}, parts
    resting = {r["variant"]: r for r in sp if r["part"] == "resting"}
    assert set(resting) == {"spring", "rigid"}
    # the hanging rope came to rest (its frames are skipped) and holds the avatar's weight
    assert all(float(r["skipped_share"]) > 0.5 and float(r["weight_off"]) < 1e-3 for r in resting.values()), resting
    demos = {(r["case"], r["variant"]) for r in sp if r["part"] == "demos"}
    assert demos == {(f"demo_{k}", v) for k in ("spring", "rigid", "straight") for v in ("headless", "with .rrd")}
    assert all(float(r["rtf"]) > 0 for r in sp if r["part"] in ("demos", "chains"))
    sim = {r["case"]: r for r in sp if r["part"] == "sim"}
    assert set(sim) == {"60 Hz idle", "60 Hz hanging", "240 Hz swinging"}, set(sim)
    assert all(0 < float(r["cpu_share"]) for r in sim.values())
    assert 9.0 < float(sim["60 Hz hanging"]["rope_length"]) < 10.6  # hanging on about 10 m
    assert 11.0 < float(sim["240 Hz swinging"]["rope_length"]) < 12.9  # about 120 points of 0.1 m
    summary = (out / "summary_quick.md").read_text()
    assert "Machine and date" in summary and "Goals and invariants" in summary and "### Speed" in summary
