"""rope_sim.sweep.pool: the runs a worker holds ahead (prefetch), time limits and lost workers."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from rope_sim.sweep import pool
from sweep_tasks import die_once, stuck_at_1

PY = sys.executable

# Big items with big results: a run sent ahead to a busy worker would fill the pipe while that
# worker fills the other way with its result, each process waiting for the other.
BIG = """
from rope_sim.sweep.pool import run_pool
got = list(run_pool(bytes, [bytes(1_000_000)] * 6, 2, None, method={method!r}))
assert sorted(i for i, _ in got) == list(range(6)), got
assert all(o.ok and len(o.value) == 1_000_000 for _, o in got)
print("all six")
"""


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_big_items_with_big_results_do_not_hang_the_pool(method):
    proc = subprocess.Popen([PY, "-c", BIG.format(method=method)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=60)  # a hang guard, not a speed check: it takes ~1 s
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("the pool hung: the parent and a worker each blocked sending to the other")
    assert proc.returncode == 0 and "all six" in out, err


def test_a_big_run_waiting_for_a_free_worker_is_pickled_once(monkeypatch):
    dumps = pool.ForkingPickler.dumps
    pickled = []

    def counting(obj, *args, **kw):
        if isinstance(obj, tuple) and len(obj) == 4 and obj[1] is nap_len:  # a run's message
            pickled.append(obj[0])
        return dumps(obj, *args, **kw)

    monkeypatch.setattr(pool.ForkingPickler, "dumps", counting)
    items = [(0.05, bytes(pool.AHEAD_BYTES + 1))] * 6  # too big to go ahead: each waits at the head
    got = list(pool.run_pool(nap_len, items, 2, None, method="fork"))
    assert sorted(i for i, _ in got) == list(range(6)) and all(o.ok for _, o in got)
    assert sorted(pickled) == list(range(6))  # once each, however often the head was looked at


def nap_len(x):
    s, data = x
    time.sleep(s)
    return len(data)


def nap(x):
    """Item (seconds, value): sleeps, then returns the value."""
    s, v = x
    time.sleep(s)
    return v


def test_a_run_held_behind_a_long_one_gets_its_own_time_limit(monkeypatch):
    # one worker, so the second run is held (sent ahead) behind the first; each run is within
    # its limit, the two together are past limit + grace: the second must not be killed
    monkeypatch.setattr(pool, "KILL_GRACE", 0.5)
    items = [(0.8, 0), (0.8, 1), (0.0, 2), (0.0, 3)]
    got = list(pool.run_pool(nap, items, 1, 1.0, method="fork"))
    assert sorted(i for i, _ in got) == [0, 1, 2, 3]
    assert all(o.ok for _, o in got), [o.error for _, o in got]
    assert [o.value for _, o in sorted(got, key=lambda g: g[0])] == [0, 1, 2, 3]


def test_a_stuck_run_is_killed_and_the_run_held_behind_it_runs_once(monkeypatch):
    monkeypatch.setattr(pool, "KILL_GRACE", 0.3)
    got = list(pool.run_pool(stuck_at_1, range(6), 1, 0.3, method="fork"))
    assert sorted(i for i, _ in got) == list(range(6))  # every run once: none lost, none twice
    outs = dict(got)
    assert outs[1].error.startswith("time limit: killed") and not outs[1].ok
    assert all(outs[i].ok and outs[i].value == i for i in (0, 2, 3, 4, 5))
    assert all(o.lost == 0 for o in outs.values())  # a killed run is not a lost worker


def test_the_run_held_behind_a_dying_one_goes_back_to_the_queue_and_runs_once(tmp_path):
    # one worker: it holds runs 0 and 1, then 1 and 2; it dies under 1
    items = [(x, str(tmp_path / "died"), 1) for x in range(6)]
    got = list(pool.run_pool(die_once, items, 1, None, method="fork"))
    assert sorted(i for i, _ in got) == list(range(6))  # each run yielded once
    outs = dict(got)
    assert all(outs[i].ok and outs[i].value == 100 + i for i in range(6))
    assert [outs[i].lost for i in range(6)] == [0, 1, 0, 0, 0, 0]  # run 2 had not started


def _ready_then_die_once(conn, marker):
    if not os.path.exists(marker):
        open(marker, "w").close()
        conn.send("ready")
        os._exit(4)
    _serve(conn)


_serve = pool._serve


def test_a_worker_that_dies_right_after_it_is_ready_is_replaced(tmp_path, monkeypatch):
    marker = str(tmp_path / "died")
    monkeypatch.setattr(pool, "_serve", lambda conn: _ready_then_die_once(conn, marker))
    got = list(pool.run_pool(abs, [-x for x in range(5)], 1, None, method="fork"))
    assert os.path.exists(marker)
    assert sorted(i for i, _ in got) == list(range(5))
    assert all(o.ok and o.value == i for i, o in got)


ORPHANS = """
import time
from rope_sim.sweep.pool import run_pool
for i, o in run_pool(time.sleep, [0.05] * 10000, 2, None, method={method!r}):
    print(i, flush=True)
"""


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_workers_end_when_the_sweeps_process_is_killed(method):
    import psutil

    proc = subprocess.Popen([PY, "-c", ORPHANS.format(method=method)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        for _ in range(20):  # the workers are up and running
            proc.stdout.readline()
        workers = [c for c in psutil.Process(proc.pid).children() if "resource_tracker" not in " ".join(c.cmdline())]
        assert len(workers) == 2
        proc.kill()
        proc.wait()
        # each finishes the runs it holds, then sees the end of its pipe (a bound on the wait, not a speed check)
        gone, alive = psutil.wait_procs(workers, timeout=30)
        assert alive == [], "orphaned workers wait for ever for a sweep that is gone"
        assert b"Traceback" not in proc.stderr.read()  # nor do they print one on the way out
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def blas_threads(_=None):
    """OpenBLAS's thread count in this process (numpy's)."""
    import numpy  # noqa: F401 - loads OpenBLAS

    from threadpoolctl import threadpool_info

    counts = [i["num_threads"] for i in threadpool_info() if i["internal_api"] == "openblas"]
    return counts[0] if counts else None


def test_a_forked_worker_runs_one_blas_thread():
    # numpy is loaded before the fork, so OPENBLAS_NUM_THREADS set in the worker comes too late
    before = blas_threads()
    assert before is not None  # the pinned numpy's bundled OpenBLAS
    got = dict(pool.run_pool(blas_threads, range(4), 2, None, method="fork"))
    assert [got[i].value for i in range(4)] == [1] * 4
    assert blas_threads() == before  # the sweep's own process is left as it was


def unsendable_at_1(x):
    return (lambda: x) if x == 1 else x


def test_a_result_that_cannot_be_sent_back_fails_alone_and_in_order():
    # one worker holding the next run ahead: the failed answer keeps the runs' order
    got = list(pool.run_pool(unsendable_at_1, range(5), 1, None, method="fork"))
    assert [i for i, _ in got] == list(range(5))
    outs = dict(got)
    assert not outs[1].ok and outs[1].error.startswith("exception: the result cannot be sent back")
    assert all(outs[i].ok and outs[i].value == i for i in (0, 2, 3, 4))


# --- Dask: a chunk Dask gives up on ----------------------------------------------------------
def test_dask_a_chunk_killed_with_its_worker_is_sent_again_run_by_run(tmp_path, monkeypatch):
    from rope_sim.sweep.cluster import LoopbackCluster
    from rope_sim.sweep.dask_backend import chunks, run_dask

    assert len(chunks(16, 1)[0]) > 1  # run 2 shares its chunk with others
    # Dask gives up on a task the first time its worker dies under it (the default is the
    # fourth): the runs that shared the killer's chunk must still run, not come back as lost
    monkeypatch.setenv("DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES", "0")
    tests = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the workers import sweep_tasks
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")]))
    marker = str(tmp_path / "died")
    with LoopbackCluster(1) as cluster:
        got = list(run_dask(die_once, [(x, marker, 2) for x in range(16)], cluster.address, None))
    assert os.path.exists(marker)  # the worker did die under run 2
    assert sorted(i for i, _ in got) == list(range(16))  # each run once
    assert all(o.ok for _, o in got), [(i, o.error) for i, o in got if not o.ok]
    assert [o.value for _, o in sorted(got, key=lambda g: g[0])] == [100 + x for x in range(16)]


def spin_or_fail(x):
    """x < 0: fails; x == 0: loops (checking its deadline, as the scenario runner does); else x."""
    from rope_sim.sweep.runner import check_deadline

    if x < 0:
        raise ValueError("negative")
    while x == 0:
        check_deadline()
        time.sleep(0.005)
    return x


def test_dask_a_chunk_keeps_each_runs_own_failure_and_time_limit():
    # in a thread, as in a Dask worker (no timer signal there): each run gets its own deadline
    import threading

    from rope_sim.sweep.dask_backend import call_chunk

    got = []
    t = threading.Thread(target=lambda: got.extend(call_chunk(spin_or_fail, [0, 1, -1, 0, 2], 0.1)))
    t.start()
    t.join(60)
    assert [o.ok for o in got] == [False, True, False, False, True]
    assert got[0].error.startswith("time limit") and got[3].error.startswith("time limit")
    assert got[2].error == "exception: ValueError: negative" and [got[1].value, got[4].value] == [1, 2]
