"""The straight rope's kernels (the scalar projections of core/ropes/projection.py, the corner
search of wrap.py and corners.py) against the same source run as plain Python
(jit.python_version): what ROPE_SIM_JIT=0 runs. With the JIT off both sides are the same function
and the comparison holds trivially."""
from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.core import corners, jit
from rope_sim.core.corners import CornerIndex
from rope_sim.core.ropes import chain_solver, elastic_kernels, grip, projection, straight, straight_kernels, wrap
from rope_sim.core.world import World

TOL_M = 1e-9  # m


def _cases(seed: int, count: int):
    """Random one-segment problems around a 6 m rope: slack, taut, stretched, turned a little or a lot."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        rest = float(rng.uniform(0.5, 8.0))
        q = complex(*rng.uniform(-5.0, 5.0, 2))
        ang = float(rng.uniform(-math.pi, math.pi))
        a = q + rest * float(rng.uniform(0.9, 1.1)) * cmath.exp(1j * ang)
        start = q + (a - q) * cmath.exp(1j * float(rng.choice([0.0, 1e-3, 0.03, 0.5])))
        w1 = 1.0 / float(rng.uniform(0.5, 50.0))
        alpha = rest / float(rng.choice([1e3, 1e5, 1e8])) / (1 / 120) ** 2
        yield q, a, start, w1, rest, alpha


def _close(x: complex, y: complex) -> bool:
    return abs(x - y) < TOL_M


def test_project_pinned_kernel_matches_python():
    py = jit.python_version(projection.project_pinned)
    seen = {"taut": 0, "slack": 0}
    for q, a, start, w1, rest, alpha in _cases(1, 400):
        for s in (start, None):
            args = (q, a, s, w1, rest, alpha, 0.0, 10, 1e-7 * rest, chain_solver.SHAKE_PASSES,
                    chain_solver.SHAKE_STALL)
            ka, kact, kpasses, klam = projection.project_pinned(*args)
            pa, pact, ppasses, plam = py(*args)
            assert _close(ka, pa) and kact == pact and kpasses == ppasses
            assert klam == pytest.approx(plam, rel=1e-9, abs=1e-15)
            seen["taut" if pact else "slack"] += 1
    assert seen["taut"] > 100 and seen["slack"] > 100


def test_grounded_kernel_matches_python():
    py = jit.python_version(projection.grounded_kernel)
    held = 0
    for q, a, _, w1, rest, alpha in _cases(2, 400):
        for w0, grip_h2 in ((0.0, 1.0), (0.5, 1.0), (0.5, 1e-3)):
            args = (q, a, w0, w1, rest, alpha, 0.0, 10, 1e-7 * rest, grip_h2)
            k, p = projection.grounded_kernel(*args), py(*args)
            assert k[0] == p[0] and k[4] == p[4]
            assert _close(k[1], p[1]) and _close(k[2], p[2])
            assert k[3] == pytest.approx(p[3], rel=1e-9, abs=1e-15)
            held += bool(p[0])
    assert 100 < held < 1100  # the grip held some and failed others


def _standing_reel_world() -> World:
    world = World(scenes.open_box(), {"rope.type": "straight", "rope.damping": 20.0}, (20.0, 1.0))
    world.step(30)  # land
    assert world.attach((23.0, 25.0)).ok
    return world


@pytest.mark.parametrize("scene", ["peg swing", "standing, reeled in and out"])
def test_the_rope_moves_the_same_with_the_kernels_and_in_plain_python(scene, monkeypatch):
    calls = []

    def counted(fn):
        def call(*args):
            calls.append(fn)
            return fn(*args)
        return call

    def run(python: bool) -> np.ndarray:
        if python:  # every kernel the straight rope calls, and the kernels they call, as Python
            monkeypatch.setattr(projection, "closest_pinned", jit.python_version(projection.closest_pinned))
            monkeypatch.setattr(projection, "grounded_kernel", counted(jit.python_version(projection.grounded_kernel)))
            monkeypatch.setattr(projection, "holds_sideways", jit.python_version(grip.holds_sideways))
            monkeypatch.setattr(straight, "project_pinned", counted(jit.python_version(projection.project_pinned)))
            monkeypatch.setattr(wrap, "first_by_angle", counted(jit.python_version(wrap.first_by_angle)))
            monkeypatch.setattr(corners, "grid_query", counted(jit.python_version(corners.grid_query)))
            # the usual substep's kernel, and the kernels it calls
            monkeypatch.setattr(straight, "common_substep", jit.python_version(straight_kernels.common_substep))
            monkeypatch.setattr(straight_kernels, "project_pinned",
                                counted(jit.python_version(projection.project_pinned)))
            monkeypatch.setattr(straight_kernels, "first_by_angle", counted(jit.python_version(wrap.first_by_angle)))
            # the free flight's kernels (elastic_kernels.py), wherever they are called from
            monkeypatch.setattr(elastic_kernels, "_pull", jit.python_version(elastic_kernels._pull))
            for module in (straight, straight_kernels):
                monkeypatch.setattr(module, "micro_steps", counted(jit.python_version(elastic_kernels.micro_steps)))
                monkeypatch.setattr(module, "integrate_pinned",
                                    counted(jit.python_version(elastic_kernels.integrate_pinned)))
        if scene == "peg swing":
            world, inputs = scenes.peg_pendulum("straight", params={"rope.damping": 5.0}), [(0, 0)] * 400
        else:
            world = _standing_reel_world()
            inputs = [(1, 0)] * 30 + [(0, -1)] * 120 + [(0, 0)] * 60 + [(0, 1)] * 60 + [(-1, 0)] * 60
        out = []
        for move in inputs:
            world.set_input(*move)
            world.step()
            b = world.avatar.body
            out.append((b.position.x, b.position.y, world.rope.tension, world.rope.passes))
        monkeypatch.undo()
        return np.array(out)

    kernels, python = run(False), run(True)
    assert len(calls) > len(python)  # the plain-Python side did run
    if scene == "peg swing":  # its sweeps met corners: the corner search ran as Python too
        assert jit.python_version(wrap.first_by_angle) in calls and jit.python_version(corners.grid_query) in calls
    assert np.abs(kernels[:, :2] - python[:, :2]).max() < TOL_M
    assert np.abs(kernels[:, 2] - python[:, 2]).max() < 1e-6 * max(1.0, np.abs(python[:, 2]).max())
    assert (kernels[:, 3] == python[:, 3]).all()
    assert np.ptp(python[:, 1]) > 0.5 and python[:, 2].max() > 10.0  # it moved, on a taut rope


@pytest.mark.skipif(not jit.ENABLED, reason="ROPE_SIM_JIT=0: nothing is compiled")
def test_warm_up_compiles_what_the_rope_calls():
    # After projection.warm_up the straight rope's calls find their specializations ready: a
    # frame that compiled one would stall for seconds on a first start.
    projection.warm_up()
    kernels = (projection.project_pinned, projection.closest_pinned, projection.grounded_kernel, grip.holds_sideways,
               corners.grid_query, wrap.first_by_angle)
    before = [len(k.signatures) for k in kernels]
    assert all(before)
    world = _standing_reel_world()
    for move in [(1, 0)] * 20 + [(0, -1)] * 60 + [(0, 0)] * 20:  # walk, reel in standing: every path
        world.set_input(*move)
        world.step()
    assert [len(k.signatures) for k in kernels] == before


def test_corner_search_kernels_match_python():
    # Random corners and swept triangles, some corners exactly on the sweep's first side (EDGE).
    rng = np.random.default_rng(7)
    pts = np.round(rng.uniform(0.0, 10.0, size=(400, 2)) / 0.32) * 0.32
    index = CornerIndex(pts, 0.32)
    kx, ky, nx, ny, cs, ce, order = index._dense
    grid_py, first_py = jit.python_version(corners.grid_query), jit.python_version(wrap.first_by_angle)
    found = {"none": 0, "hit": 0, "edge": 0}
    for _ in range(300):
        p, a0 = rng.uniform(-1.0, 11.0, 2), rng.uniform(-1.0, 11.0, 2)
        if rng.random() < 0.3:  # a corner on the line p->a0: an edge candidate
            a0 = p + 1.5 * (pts[rng.integers(len(pts))] - p)
        a1 = a0 + rng.uniform(-3.0, 3.0, 2)
        box = (min(p[0], a0[0], a1[0]), min(p[1], a0[1], a1[1]), max(p[0], a0[0], a1[0]), max(p[1], a0[1], a1[1]))
        outs = np.zeros(len(pts), np.int64), np.zeros(len(pts), np.int64)
        n = [g(*box, 0.32, kx, ky, nx, ny, cs, ce, order, pts, o) for g, o in zip((corners.grid_query, grid_py), outs)]
        assert n[0] == n[1] and np.array_equal(outs[0][:n[0]], outs[1][:n[1]])
        idx = outs[0][:n[0]]
        d0, d1 = a0 - p, a1 - p
        area = d0[0] * d1[1] - d0[1] * d1[0]
        args = (*p, *a0, *a1, 1.0 if area > 0 else -1.0, math.hypot(*d0), math.hypot(*d1), pts, idx, -1)
        k = wrap.first_by_angle(*args)
        assert k == first_py(*args)
        found["edge" if k == wrap.EDGE else "none" if k < 0 else "hit"] += 1
    assert min(found.values()) > 0, found
