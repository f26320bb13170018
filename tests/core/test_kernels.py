"""The compiled rope kernels against the same source run as plain Python, and their cache.

``jit.python_version(k)`` is the kernel's own source, uncompiled: the reference. Inputs are
recorded from real scenes. The whole-scene comparison runs the JIT-off side in a subprocess
(``ROPE_SIM_JIT`` is read at import).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rope_sim import scenes
from rope_sim.core import jit
from rope_sim.core.ropes import body_mirror
from rope_sim.core.ropes import chain_kernels as ck
from rope_sim.core.ropes import contact
from rope_sim.core.ropes import elastic_kernels as ek
from rope_sim.core.ropes import straight
from rope_sim.core.ropes import warm_up
from rope_sim.core.ropes.base import RopeOptions
from rope_sim.core.ropes import linalg_kernels as lk
from rope_sim.core.ropes import motion_kernels as mk
from rope_sim.core.ropes import shake_kernels as sk
from rope_sim.core.ropes import substep_kernels as stk

pytestmark = pytest.mark.skipif(not jit.ENABLED, reason="compares the compiled kernels with Python")
PKG = Path(__file__).resolve().parents[2] / "src" / "rope_sim"


def _copy(x):
    return x.copy() if isinstance(x, np.ndarray) else x


def _bodies_only(args):
    """mirrored_substep's arguments with its (memory, slots) cut down to the chosen bodies' words:
    the mirror's view spans the heap between them, which can be megabytes."""
    memory, slots = args[0], args[1]
    words = body_mirror.WORDS
    compact = np.concatenate([memory[s:s + words] for s in slots[1:]])
    return (compact, np.concatenate(([-1], np.arange(len(slots) - 1) * words)).astype(np.int64)) + args[2:]


def _record(monkeypatch, module, name, calls, every=11, limit=40, prepare=lambda args: args):
    fn = getattr(module, name)
    seen = [0]

    def recorder(*args):
        if seen[0] % every == 0 and len(calls) < limit:
            calls.append(tuple(_copy(a) for a in prepare(args)))
        seen[0] += 1
        return fn(*args)

    monkeypatch.setattr(module, name, recorder)


@pytest.fixture(scope="module")
def recorded():
    """Kernel inputs from a few seconds of real scenes: {kernel name: [args, ...]}."""
    def scenes_run(frames_scale=1.0):
        fine = scenes.pendulum("spring", 10.0, 60.0, {"rope.segment_length": 0.1})
        # (frames: the chain over the peg touches it from frame 115 on, which runs the contact rounds)
        for world, frames in ((scenes.pendulum("spring"), 90), (scenes.hanging("rigid"), 90),
                              (scenes.peg_pendulum("straight"), 240), (scenes.peg_pendulum("spring"), 150),
                              (fine, 90)):
            if world.rope.kind == "straight":  # the straight rope through the projection's kernels too
                world.rope.ctx.options = RopeOptions(pinned_fast_path=False, free_flight=False)
            world.step(max(1, int(frames_scale * frames)))
        # and its free flight through the Python steps, which call the integrator from Python
        flight = scenes.peg_pendulum("straight")
        flight.rope.ctx.options = RopeOptions(common_kernel=False)
        flight.step(max(1, int(frames_scale * 240)))

    # Every kernel these scenes call is compiled before the recorders replace the module globals
    # that kernels call (numba binds a callee when it compiles its caller; a recorder is plain
    # Python): the warm-up covers the default step, a short run the reference path the straight
    # rope takes here (SHAKE's kernels), which an empty cache would otherwise compile while patched.
    for kind in ("spring", "straight"):
        warm_up(kind)
    scenes_run(0.1)
    mp = pytest.MonkeyPatch()
    calls = {name: [] for name in ("gauss_newton", "closest", "project", "damp", "restore_swing", "push_out",
                                   "mirrored_substep", "chain_substep", "contact_rounds", "integrate_pinned")}
    # The chain rope's substep runs as one kernel calling the others; its own source run as Python
    # calls them through their modules, so the recorders below see their inputs too.
    mp.setattr(stk, "mirrored_substep", jit.python_version(stk.mirrored_substep))
    _record(mp, stk, "mirrored_substep", calls["mirrored_substep"], prepare=_bodies_only)
    mp.setattr(stk, "chain_substep", jit.python_version(stk.chain_substep))
    _record(mp, stk, "chain_substep", calls["chain_substep"])
    _record(mp, stk, "contact_rounds", calls["contact_rounds"], every=3)  # (a chain over a peg)
    for module, name in ((ck, "gauss_newton"), (sk, "project"), (mk, "damp"), (mk, "restore_swing")):
        _record(mp, module, name, calls[name])
    _record(mp, sk, "closest", calls["closest"], every=1)  # (after a wrap: rare)
    _record(mp, contact, "push_out_kernel", calls["push_out"])
    _record(mp, straight, "integrate_pinned", calls["integrate_pinned"], every=7)
    try:
        scenes_run()
    finally:
        mp.undo()
    # and a one-sided chain, some segments slack
    rng = np.random.default_rng(2)
    z = np.cumsum(np.concatenate(([0j], 0.5 * np.exp(1j * rng.uniform(-2, -1, 6)))))
    w = np.concatenate(([0.0], np.full(5, 50.0), [0.2]))
    rest = np.abs(np.diff(z)) * rng.choice([0.97, 1.02], 6)
    calls["closest"].append((z.view(np.float64).copy(), w, rest, np.full(6, 1e-4), np.zeros(6), 30, 1e-10, True,
                             np.ones(6, dtype=bool)))
    for name, c in calls.items():
        assert c, f"no {name} call recorded"
    return calls


def _same(a, b, scale=1.0):
    """Compiled and Python results agree to rounding (arrays elementwise, the rest exactly)."""
    if isinstance(a, tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y, scale)
    elif isinstance(a, np.ndarray):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale)
    else:
        assert a == b


@pytest.mark.parametrize("name", ["gauss_newton", "closest", "project", "damp", "restore_swing", "push_out",
                                  "mirrored_substep", "chain_substep", "contact_rounds", "integrate_pinned"])
def test_each_kernel_matches_its_python_source_on_recorded_inputs(recorded, name):
    k = {"gauss_newton": ck.gauss_newton, "closest": sk.closest, "project": sk.project, "damp": mk.damp,
         "restore_swing": mk.restore_swing, "push_out": contact.push_out_kernel,
         "mirrored_substep": stk.mirrored_substep, "chain_substep": stk.chain_substep,
         "contact_rounds": stk.contact_rounds, "integrate_pinned": ek.integrate_pinned}[name]
    for args in recorded[name]:
        a1, a2 = [_copy(x) for x in args], [_copy(x) for x in args]
        got = k(*a1)
        want = jit.python_version(k)(*a2)
        _same(got, want, scale=30.0)
        for x, y in zip(a1, a2):  # the in-place outputs (multipliers, active masks) too
            if isinstance(x, np.ndarray):
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_full_newton_kernel_matches_its_python_source(recorded):
    done = 0
    for z_pred, w, rest, alpha_t, lam, *_ in recorded["gauss_newton"]:
        runs = []
        for fn in (ck.kkt_newton, jit.python_version(ck.kkt_newton)):
            z, lm = z_pred.copy(), lam.copy()
            passes = fn(z, z_pred, w, rest, alpha_t, lm, 20, 1e-9, 0, 1e-12)
            runs.append((z, lm, passes))
        _same(runs[0], runs[1], scale=30.0)
        done += runs[0][2] > 0
    assert done  # it did take Newton steps


def test_explicit_forces_kernel_matches_its_python_source():
    rng = np.random.default_rng(5)
    z = np.cumsum(rng.normal(0, 0.3, 22))
    v = rng.normal(0, 1.0, 22)
    args = (z, v, np.full(10, 0.25), np.full(10, 8e4), np.full(10, 4.0))
    _same(mk.explicit_forces(*args), jit.python_version(mk.explicit_forces)(*args), scale=1e5)


def test_the_glue_kernels_match_their_python_source():
    rng = np.random.default_rng(9)
    z = np.cumsum(rng.normal(0, 0.3, 26))
    v, zp = rng.normal(0, 1.0, 26), z + rng.normal(0, 1e-3, 26)
    w = np.concatenate(([0.0], np.full(11, 80.0), [0.2]))
    movable = np.arange(13) > 0
    cases = [(mk.projected_velocities, (v, z, zp, w, 1 / 120, np.full(12, 0.02), True)),
             (mk.projected_velocities, (v, z, zp, w, 1 / 120, np.ones(1), False)),
             (mk.state_summary, (z, v)), (mk.movable_bounds, (z, movable)),
             (mk.states_close, (z, v, z + 1e-12, v, 1e-11, 1e-9)), (mk.states_close, (z, v, z + 1e-10, v, 1e-11, 1e-9))]
    for fn, args in cases:
        _same(fn(*args), jit.python_version(fn)(*args), scale=100.0)
    assert mk.states_close(*cases[4][1]) and not mk.states_close(*cases[5][1])


def _tridiag(rng, n):
    return rng.uniform(-1, 1, n - 1), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n - 1)


def test_the_solvers_give_the_dense_solution_compiled_and_as_python():
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 17):
        e = rng.uniform(-1, 1, n - 1)
        d = 2.5 + rng.uniform(0, 1, n)  # diagonally dominant: SPD
        b = rng.normal(size=n)
        dense = np.diag(d) + np.diag(e, 1) + np.diag(e, -1)
        for fn in (lk.spd_tridiag_solve, jit.python_version(lk.spd_tridiag_solve)):
            x = np.empty(n)
            assert fn(d.copy(), e.copy(), b, x) == 0
            np.testing.assert_allclose(dense @ x, b, atol=1e-12)
        dl, dg, du = _tridiag(rng, n)
        dg[0] = 1e-3 * dg[0]  # a tiny first pivot: partial pivoting must swap rows
        dense = np.diag(dg) + np.diag(du, 1) + np.diag(dl, -1)
        for fn in (lk.tridiag_solve, jit.python_version(lk.tridiag_solve)):
            x = b.copy()
            assert fn(dl.copy(), dg.copy(), du.copy(), x) == 0
            np.testing.assert_allclose(dense @ x, b, atol=1e-10)
        m = rng.normal(size=(2 * n, 2 * n)) * (np.abs(np.subtract.outer(range(2 * n), range(2 * n))) <= 3)
        spd = m @ m.T + 2 * n * np.eye(2 * n)
        spd *= np.abs(np.subtract.outer(range(2 * n), range(2 * n))) <= 3  # keep it banded (still SPD here)
        ab = np.zeros((4, 2 * n))
        for r in range(min(4, 2 * n)):
            ab[r, :2 * n - r] = np.diag(spd, -r)
        bb = rng.normal(size=2 * n)
        for fn in (lk.band_ldl_solve, jit.python_version(lk.band_ldl_solve)):
            x = bb.copy()
            assert fn(ab.copy(), x) == 0
            np.testing.assert_allclose(spd @ x, bb, atol=1e-10)
    # where LAPACK reports failure, so do they (the callers then fall back)
    assert lk.spd_tridiag_solve(np.array([1.0, -1.0]), np.array([0.5]), np.ones(2), np.empty(2)) == 2
    assert lk.tridiag_solve(np.zeros(1), np.zeros(2), np.zeros(1), np.ones(2)) == 1
    assert lk.band_ldl_solve(np.array([[1.0, 1.0], [2.0, 0.0]]), np.ones(2)) == 2


# --- whole scenes: the compiled path against the Python reference over 10 s ----------------------
SCENE_RUN = textwrap.dedent("""
    import json, sys
    import numpy as np
    from rope_sim import scenes
    from rope_sim.core import jit
    built = {
        "pendulum spring": lambda: scenes.pendulum("spring"),
        "pendulum rigid": lambda: scenes.pendulum("rigid"),
        "pendulum straight": lambda: scenes.pendulum("straight"),
        "hanging spring": lambda: scenes.hanging("spring"),
        "hanging rigid": lambda: scenes.hanging("rigid"),
        "hanging straight": lambda: scenes.hanging("straight"),
        "peg_pendulum straight": lambda: scenes.peg_pendulum("straight"),
        "peg_pendulum spring": lambda: scenes.peg_pendulum("spring"),
        "pinned_chain spring": lambda: scenes.pinned_chain("spring", (23.0, 21.0)),
    }
    out = {"jit": jit.ENABLED}
    for name, make in built.items():
        world = make()
        frames = int(round(10.0 * world.params["physics.rate"]))
        track = []
        for _ in range(frames):
            world.step()
            track.append(np.asarray(world.rope.points()).ravel().tolist())
        out[name] = track
    json.dump(out, sys.stdout)
""")


def _run_scenes(jit_on: bool) -> dict:
    env = {**os.environ, "ROPE_SIM_JIT": "1" if jit_on else "0"}
    done = subprocess.run([sys.executable, "-c", SCENE_RUN], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_compiled_and_python_paths_agree_over_10_s_of_every_scene():
    # every frame of 10 s at each scene's own rate (60 Hz x 2 substeps: 600 frames)
    compiled, python = _run_scenes(True), _run_scenes(False)
    assert compiled.pop("jit") and not python.pop("jit")
    assert set(compiled) == set(python)
    for name in compiled:
        a, b = compiled[name], python[name]
        assert len(a) == len(b) == 600, name
        worst = max(float(np.max(np.abs(np.subtract(x, y)))) for x, y in zip(a, b))
        assert worst < 1e-9, f"{name}: compiled and Python paths {worst:.2e} m apart"


# --- the cache -----------------------------------------------------------------------------------
STATS = textwrap.dedent("""
    import json, sys
    from rope_sim.core import jit
    from rope_sim.core.ropes import warm_up
    for kind in sys.argv[1:]:
        warm_up(kind)
    print(json.dumps(jit.cache_stats()))
""")


def _stats(*kinds, env=None) -> dict:
    done = subprocess.run([sys.executable, "-c", STATS, *kinds], env=env or dict(os.environ),
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_second_start_compiles_nothing():
    _stats("spring", "rigid", "straight")  # (compiles into the cache if this checkout has none yet)
    stats = _stats("spring", "rigid", "straight")
    assert stats and "rope_sim.core.ropes.chain_kernels.gauss_newton" in stats
    compiled = {k: v for k, v in stats.items() if v[1]}
    assert not compiled, f"compiled again: {compiled}"
    assert all(hits > 0 for hits, _ in stats.values())  # every kernel came from the cache


def test_a_rope_type_loads_only_its_own_kernels():
    straight_only = _stats("straight")
    assert "rope_sim.core.ropes.projection.project_pinned" in straight_only
    assert not any(k.startswith("rope_sim.core.ropes.chain_kernels.gauss") for k in straight_only)
    chain_only = _stats("spring")
    assert "rope_sim.core.ropes.chain_kernels.gauss_newton" in chain_only
    assert "rope_sim.core.ropes.projection.project_pinned" not in chain_only


def test_a_read_only_install_caches_in_the_user_cache_directory(tmp_path):
    # a copy of the package whose source directories cannot take a __pycache__ (chmod would not
    # stop root, so a plain file named __pycache__ blocks it as a read-only tree does)
    tree = tmp_path / "install"
    shutil.copytree(PKG / "rope_sim", tree / "rope_sim", ignore=shutil.ignore_patterns("__pycache__"))
    for d in [tree / "rope_sim", *(p for p in (tree / "rope_sim").rglob("*") if p.is_dir())]:
        (d / "__pycache__").write_text("")
    for p in tree.rglob("*"):
        p.chmod(0o555 if p.is_dir() else 0o444)
    user = tmp_path / "user-cache"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(tree), XDG_CACHE_HOME=str(user), PYTHONDONTWRITEBYTECODE="1")
    code = ("from rope_sim.core.ropes import linalg_kernels as lk; import numpy as np; "
            "print(lk.__file__); print(lk.max_abs(np.ones(3), 0, 3, 1))")
    try:
        done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert done.stdout.splitlines()[0].startswith(str(tree))  # the copy, not the work tree
        index = list(user.rglob("*.nbi"))
        assert any("max_abs" in p.name for p in index), index
        assert not list(tree.rglob("*.nbi"))
    finally:
        for p in tree.rglob("*"):
            p.chmod(0o755 if p.is_dir() else 0o644)


def test_a_direct_call_gives_the_dispatched_result_and_skips_nothing_it_should_not():
    """jit.direct: the compiled entry point once the kernel has exactly one signature (the same
    numbers as the dispatcher's call), the kernel itself before that and for a plain function."""
    def plain(a, b):
        return a + b

    import numba

    assert jit.direct(plain) is plain
    k = numba.njit(lambda x, w: (x * w).sum() + 1.5)  # a fresh dispatcher: nothing compiled yet
    assert jit.direct(k) is k
    x = np.linspace(0.0, 1.0, 7)
    want = k(x, 0.25)
    entry = jit.direct(k)
    assert entry is not k and jit.direct(k) is entry  # (resolved once, then kept)
    assert entry(x, 0.25) == want
    assert entry(x, 1) == k(x, 1.0)  # a Python int for a float parameter is converted
    with pytest.raises(TypeError):
        entry(x.astype(np.int32), 0.25)  # an array of another type is refused, not misread
