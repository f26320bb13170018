"""rope_sim.sweep.pool: the runs a worker holds ahead (prefetch), time limits and lost workers."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from rope_sim.sweep import pool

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


def stuck_at(x):
    """Ignores its timer signal when x == 1, as a run stuck in compiled code would."""
    if x == 1:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(60)
    return x


def test_a_stuck_run_is_killed_and_the_run_held_behind_it_runs_once(monkeypatch):
    monkeypatch.setattr(pool, "KILL_GRACE", 0.3)
    got = list(pool.run_pool(stuck_at, range(6), 1, 0.3, method="fork"))
    assert sorted(i for i, _ in got) == list(range(6))  # every run once: none lost, none twice
    outs = dict(got)
    assert outs[1].error.startswith("time limit: killed") and not outs[1].ok
    assert all(outs[i].ok and outs[i].value == i for i in (0, 2, 3, 4, 5))
    assert all(o.lost == 0 for o in outs.values())  # a killed run is not a lost worker
