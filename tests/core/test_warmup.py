"""The kernels' warm-up: what it compiles, where, and that the step then finds it ready.

Each check runs in fresh processes on one numba cache of its own (``NUMBA_CACHE_DIR``): a first
start compiles into it, side by side in worker processes, and later starts only load from it.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from rope_sim.core import jit

pytestmark = pytest.mark.skipif(not jit.ENABLED, reason="about compiled kernels")
REPO = Path(__file__).resolve().parents[2]

START = textwrap.dedent("""
    import dataclasses, json, sys
    from rope_sim.core import jit
    from rope_sim.core.ropes import warm
    rep = warm.prepare(*warm.KINDS, workers=int(sys.argv[1]))
    print(json.dumps({**dataclasses.asdict(rep), "stats": jit.cache_stats()}))
""")

SIGNATURES = ("print(json.dumps({f'{k.py_func.__module__}.{k.py_func.__name__}': sorted(str(s) for s in "
              "k.signatures) for k in jit.KERNELS if k.signatures}))")
WARMED = textwrap.dedent("""
    import json
    from rope_sim.core import jit
    from rope_sim.core.ropes import warm_up
    warm_up("spring", "rigid", "straight")
""") + SIGNATURES

# every rope type through the scenes the tests and benchmarks use, a level of many blocks, the demos, and the playground
# (a rope on a moving crate, reeled in by an avatar standing on the ground); nothing warmed first
RUN = textwrap.dedent("""
    import json, sys
    from rope_sim import scenes
    from rope_sim.core import jit
    from rope_sim.core import scenario as S
    from rope_sim.core.world import World
    S.warm_up = lambda *kinds, **kw: 0.0
    for kind in ("spring", "rigid", "straight"):
        for world in (scenes.pendulum(kind), scenes.hanging(kind), scenes.peg_pendulum(kind),
                      scenes.pendulum(kind, 10.0, 60.0, {"rope.segment_length": 0.1})):
            world.step(300)
        big = World(scenes.lattice_level(64), {"rope.type": kind}, (10.0, 20.0))  # (its block grid)
        assert big.attach((6.0, 30.0)).ok
        big.step(300)
        S.run(S.load_scenario(sys.argv[1] + f"/scenarios/demo_{kind}.yaml"))
        S.run(S.parse_scenario({
            "level": sys.argv[1] + "/levels/playground.tmx", "duration": 3.0, "params": {"rope.type": kind},
            "inputs": [{"t": 0.5, "fire": True}, {"t": 0.6, "move": [0, -1]}, {"t": 2.5, "move": [0, 0]}],
        }, sys.argv[1] + "/scenarios/playground_pull.yaml"))
""") + SIGNATURES


def _python(code: str, cache: Path, *args) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.pop("ROPE_SIM_WARM_WORKERS", None)
    done = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, capture_output=True, text=True,
                          timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def starts(tmp_path_factory):
    """A first start with an empty cache (three workers: one per job), then a second start."""
    cache = tmp_path_factory.mktemp("numba-cache")
    first = _python(START, cache, 3)
    second = _python(START, cache, 3)
    return cache, first, second


def test_a_first_start_compiles_in_workers_and_a_second_start_compiles_nothing(starts):
    _, first, second = starts
    assert sorted(first["compiled"]) == ["chain motion", "chain projection", "straight"]
    assert first["workers"] == 3 and not first["worker_errors"]
    # the workers filled the cache: this process only loaded what they compiled
    assert set(first["stats"]) >= {"rope_sim.core.ropes.chain_kernels.gauss_newton",
                                   "rope_sim.core.ropes.projection.project_pinned"}
    assert all(hits > 0 for hits, _ in first["stats"].values())
    assert second["compiled"] == [] and second["workers"] == 0
    assert second["stats"] and all(hits > 0 and not misses for hits, misses in second["stats"].values())


def test_workers_never_compile_two_specializations_of_one_kernel_side_by_side(starts):
    # numba's cache index is one file per kernel, rewritten whole: two processes adding different
    # specializations of one kernel at once could pair one's index entry with the other's code.
    # The same specialization twice (a helper both jobs call) writes the same entry.
    _, first, _ = starts
    seen: dict[str, set] = {}
    for sigs in first["worker_signatures"]:
        for name, s in sigs.items():
            assert seen.setdefault(name, set(s)) == set(s), name
    assert "rope_sim.core.ropes.chain_kernels.directions" in seen  # (shared by two of the jobs)


def test_a_kernel_called_from_kernels_has_one_specialization_whatever_constants_it_gets(starts):
    # kkt_newton is called with passes=0 and with a variable, max_abs with constant bounds
    _, first, _ = starts
    sigs = {k: v for w in first["worker_signatures"] for k, v in w.items()}
    assert len(sigs["rope_sim.core.ropes.chain_kernels.kkt_newton"]) == 1
    assert not [k for k, v in sigs.items() if any("Literal" in s for s in v)]


def test_warm_up_compiles_exactly_the_specializations_the_step_uses(starts):
    # From a filled cache a process shows only what was called from Python: after the warm-up,
    # what it prepares; after real runs, what the step calls. Neither has what the other lacks:
    # nothing warmed that no step uses, nothing the step needs left to its first frame.
    cache, _, _ = starts
    assert _python(WARMED, cache) == _python(RUN, cache, REPO)


def test_cache_only_loads_or_refuses_and_compiles_nothing(tmp_path):
    code = textwrap.dedent("""
        import json, threading
        import numpy as np
        from rope_sim.core import jit
        from rope_sim.core.ropes import linalg_kernels as lk
        out = {}
        try:
            with jit.cache_only():
                lk.max_abs(np.ones(3), 0, 3, 1)
            out["refused"] = False
        except jit.NotCached:
            out["refused"] = True
        out["after_refusal"] = len(lk.max_abs.signatures)
        with jit.cache_only():  # another thread compiles as usual meanwhile
            t = threading.Thread(target=lambda: out.setdefault("other", lk.max_abs(np.arange(3.0), 0, 3, 1)))
            t.start()
            t.join()
            out["loaded"] = lk.max_abs(-np.arange(4.0), 0, 4, 1)  # (the other thread compiled it)
        print(json.dumps(out))
    """)
    out = _python(code, tmp_path)
    assert out == {"refused": True, "after_refusal": 0, "other": 2.0, "loaded": 3.0}


def test_jobs_share_out_costliest_first_to_the_least_loaded_worker():
    from rope_sim.core.ropes import warm

    names = ["straight", "chain motion", "chain projection", "explicit springs"]
    assert warm.share_out(names, 2) == [["chain projection"], ["chain motion", "straight", "explicit springs"]]
    assert warm.share_out(names[:1], 3) == [["straight"]]
    assert warm.jobs_for(["straight", "rigid", "spring"], explicit=True) == [
        "straight", "chain projection", "chain motion", "explicit springs"]
    assert warm.jobs_for(["rigid"], explicit=True) == ["chain projection", "chain motion"]  # (springs only)
    with pytest.raises(ValueError, match="unknown rope type 'elastic'"):
        warm.jobs_for(["elastic"])


def test_a_changed_kernel_source_anywhere_recompiles_instead_of_loading_stale_code(tmp_path):
    # numba checks a cached kernel against its own file only; its machine code holds the kernels
    # it calls from other files, so the cache is stamped with every kernel source (jit.SOURCES)
    code = textwrap.dedent("""
        import json, sys
        from rope_sim.core import jit
        if sys.argv[1] != "same":
            jit.SOURCES = sys.argv[1]  # as if another kernel file had been edited
        import numpy as np
        from rope_sim.core.ropes import linalg_kernels as lk
        lk.max_abs(np.ones(3), 0, 3, 1)
        print(json.dumps(jit.cache_stats()["rope_sim.core.ropes.linalg_kernels.max_abs"]))
    """)
    assert _python(code, tmp_path, "same") == [0, 1]  # (hits, misses): compiled into the empty cache
    assert _python(code, tmp_path, "same") == [1, 0]  # loaded
    assert _python(code, tmp_path, "edited") == [0, 1]  # another source digest: compiled again
    assert _python(code, tmp_path, "edited") == [1, 0]


def test_the_source_digest_covers_the_files_that_define_kernels_only(tmp_path):
    (tmp_path / "ropes").mkdir()
    kern = tmp_path / "ropes" / "k.py"
    kern.write_text("@kernel\ndef f(x):\n    return x\n")
    plain = tmp_path / "plain.py"
    plain.write_text("X = 1\n")
    before = jit.kernel_sources_digest(tmp_path)
    plain.write_text("X = 2\n")
    assert jit.kernel_sources_digest(tmp_path) == before
    kern.write_text("@kernel\ndef f(x):\n    return x + 1\n")
    assert jit.kernel_sources_digest(tmp_path) != before


def test_free_cores_are_the_ones_idle_now_not_the_minute_old_load_average(monkeypatch):
    from rope_sim.core.ropes import warm

    samples = iter([(1000, 400), (1100, 450)])  # 100 ticks over the window, 50 of them idle
    busy = warm.busy_cores(0.0, read=lambda: next(samples))
    assert busy == pytest.approx(0.5 * (os.cpu_count() or 1))
    assert warm.busy_cores(0.0, read=lambda: (5, 5)) is None  # the clock did not tick
    assert warm.busy_cores(0.0, read=lambda: (_ for _ in ()).throw(OSError("no /proc"))) is None

    monkeypatch.delenv(warm.WORKERS_ENV, raising=False)
    monkeypatch.setattr(warm.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(warm.os, "getloadavg", lambda: (1.9, 1.9, 1.9))  # a busy minute just ended
    monkeypatch.setattr(warm, "busy_cores", lambda: 0.1)  # ... and the cores are idle now
    assert warm._worker_count(None) == 2
    monkeypatch.setattr(warm, "busy_cores", lambda: 1.2)  # one core taken by another job
    assert warm._worker_count(None) == 1
    monkeypatch.setattr(warm, "busy_cores", lambda: None)  # no /proc/stat: the load average
    assert warm._worker_count(None) == 1
    assert warm._worker_count(3) == 3


def test_a_start_that_compiles_nothing_does_not_watch_the_cores(monkeypatch):
    from rope_sim.core.ropes import warm

    warm.prepare("straight")  # (compiled or loaded now)
    monkeypatch.setattr(warm, "busy_cores", lambda: pytest.fail("a cached start waited to count the cores"))
    assert warm.prepare("straight").compiled == []
