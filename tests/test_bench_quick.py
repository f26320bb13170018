"""The benchmarks' quick run (python -m rope_sim.bench all --quick) and the references it uses.

No wall-clock assertions: speed is only ever reported, as ratios.
"""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.bench import accuracy, main, report


# --- the references are right on their own -----------------------------------------------------
def test_axial_fundamental_matches_closed_form_for_equal_masses():
    # N equal masses m on N springs k, top fixed: ω_1 = 2·sqrt(k/m)·sin(π / (2(2N + 1)))
    n, m, ea, l = 12, 0.3, 500.0, 0.5
    f = accuracy.axial_fundamental(np.full(n, l), m, m, ea)
    k = ea / l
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


# --- the quick run ------------------------------------------------------------------------------
@pytest.mark.slow
def test_quick_run_writes_results_and_holds_the_invariants(tmp_path, capsys):
    rc = main(["all", "--quick", "--quiet", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    for name in ("accuracy.csv", "accuracy_compare.csv", "stability.csv", "scaling.csv", "summary_quick.md",
                 "accuracy_period.png"):
        assert (tmp_path / name).is_file(), name
    rows = list(csv.DictReader(open(tmp_path / "accuracy.csv")))
    ours = [r for r in rows if r["engine"] == "ours" and (int(r["rate"]), int(r["substeps"]), int(r["iterations"])) == accuracy.DEFAULT_SETTINGS]
    period = {r["model"]: float(r["error"]) for r in ours if r["case"] == "period"}
    assert set(period) == {"spring", "rigid", "straight"}
    assert all(v <= 0.01 for v in period.values()), period
    stretch = [float(r["error"]) for r in ours if r["case"] == "stretch" and r["model"] == "rigid"]
    assert stretch and stretch[0] <= 0.005
    st = list(csv.DictReader(open(tmp_path / "stability.csv")))
    default = [r for r in st if r["engine"] in ("spring", "rigid", "straight") and r["ratio"] == "100"
               and float(r["stiffness"]) == 2e4 and r["rate"] == "60" and r["segments"] == "40"]
    assert len(default) == 3 and all(r["mark"] != "exploded" for r in default), default
    summary = (tmp_path / "summary_quick.md").read_text()
    assert "Machine and date" in summary and "Goals and invariants" in summary
