"""rope_sim.sweep: specs, run ids, the local pool and Dask backends, failures, resume, determinism."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rope_sim.sweep import SpecError, execute, load_spec, run_all, run_tasks
from rope_sim.sweep import spec as spec_mod
from rope_sim.sweep.table import physics_columns
from sweep_tasks import die_once, stuck_at_1

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def write_spec(folder: Path, text: str, name: str = "spec.yaml") -> Path:
    p = folder / name
    p.write_text(text)
    return p


TINY = """
scenario: hang_still
duration: {duration}
grid:
  avatar.mass: [2.0, 8.0]
  rope.stiffness: [1e3, 2.0e4]
{extra}
"""


def tiny(folder: Path, duration=0.3, extra="") -> Path:
    return write_spec(folder, TINY.format(duration=duration, extra=extra))


def table(out: Path) -> list[dict]:
    with open(out / "results.csv") as f:
        return list(csv.DictReader(f))


def physics(out: Path, axes) -> list[tuple]:
    cols = physics_columns(axes)
    return [tuple(r[c] for c in cols) for r in table(out)]


def run_json(out: Path, rid: str) -> dict:
    return json.loads((out / "runs" / f"{rid}.json").read_text())


# --- the spec --------------------------------------------------------------------------------
def test_grid_zip_set_repeats_expand(tmp_path):
    p = write_spec(tmp_path, """
scenario: hang_still
set: {rope.type: rigid}
grid:
  avatar.mass: [2, 5, 20]
zip:
  physics.rate: [60, 120]
  physics.substeps: [2, 1]
repeats: 2
""")
    sw = load_spec(str(p))
    assert len(sw.runs) == 3 * 2 * 2
    assert sw.axes == ("avatar.mass", "physics.rate", "physics.substeps")
    pairs = {(r.values["physics.rate"], r.values["physics.substeps"]) for r in sw.runs}
    assert pairs == {(60, 2), (120, 1)}  # zipped, not crossed
    assert all(r.data["params"]["rope.type"] == "rigid" for r in sw.runs)
    assert len({r.id for r in sw.runs}) == len(sw.runs)  # repeats have ids of their own
    assert [r.id for r in load_spec(str(p)).runs] == [r.id for r in sw.runs]  # stable
    # values valid together though not with the scenario's own (rope.max_length 12 m)
    p = write_spec(tmp_path, "scenario: hang_still\ngrid:\n  rope.min_length: [1.0, 15.0]\n"
                             "  rope.max_length: [20.0, 30.0]\n")
    assert len(load_spec(str(p)).runs) == 4
    p = write_spec(tmp_path, "scenario: hang_still\nset: {rope.min_length: 15.0}\ngrid:\n"
                             "  rope.max_length: [20.0, 30.0]\n")
    assert len(load_spec(str(p)).runs) == 2


def test_run_ids_cover_values_scenario_level_and_code(tmp_path, monkeypatch):
    scen = (REPO / "scenarios" / "hang_still.yaml").read_text()
    level = (REPO / "levels" / "default.tmx").read_text()
    (tmp_path / "s.yaml").write_text(scen.replace("level: default.tmx", "level: lvl.tmx"))
    (tmp_path / "lvl.tmx").write_text(level)
    p = write_spec(tmp_path, "scenario: s.yaml\ngrid:\n  avatar.mass: [2.0, 5.0]\n")
    ids = [r.id for r in load_spec(str(p)).runs]
    # one value changed: only that run's id changes
    write_spec(tmp_path, "scenario: s.yaml\ngrid:\n  avatar.mass: [2.0, 6.0]\n")
    ids2 = [r.id for r in load_spec(str(p)).runs]
    assert ids2[0] == ids[0] and ids2[1] != ids[1]
    write_spec(tmp_path, "scenario: s.yaml\ngrid:\n  avatar.mass: [2.0, 5.0]\n")
    assert [r.id for r in load_spec(str(p)).runs] == ids
    (tmp_path / "lvl.tmx").write_text(level.replace('value="50"', 'value="50.0"'))
    assert set(r.id for r in load_spec(str(p)).runs).isdisjoint(ids)  # level contents
    (tmp_path / "lvl.tmx").write_text(level)
    (tmp_path / "s.yaml").write_text(scen.replace("level: default.tmx", "level: lvl.tmx") + "\n# edited\n")
    assert set(r.id for r in load_spec(str(p)).runs).isdisjoint(ids)  # scenario contents
    (tmp_path / "s.yaml").write_text(scen.replace("level: default.tmx", "level: lvl.tmx"))
    monkeypatch.setattr(spec_mod, "code_version", lambda record=False: "another-version")
    assert set(r.id for r in load_spec(str(p)).runs).isdisjoint(ids)  # code version


@pytest.mark.parametrize("text, field, words", [
    ("scenario: hang_still\ngrid:\n  rope.bogus: [1]\n", "grid.rope.bogus", "unknown parameter"),
    ("scenario: hang_still\ngrid:\n  avatar.mass: [5.0, -1.0]\n", "grid.avatar.mass[1]", "minimum"),
    ("scenario: hang_still\ngrid: {}\n", "grid", "empty grid"),
    ("scenario: hang_still\n", "grid", "required"),
    ("scenario: hang_still\ngrid:\n  avatar.mass: []\n", "grid.avatar.mass", "empty list"),
    ("scenario: hang_still\nset: {gravity: abc}\ngrid:\n  avatar.mass: [1.0]\n", "set.gravity", "number"),
    ("scenario: hang_still\nzip:\n  avatar.mass: [1.0, 2.0]\n  rope.mass: [0.1]\n", "zip", "one length"),
    ("scenario: hang_still\ngrid:\n  avatar.mass: [1.0]\nbogus: 1\n", "bogus", "unknown key"),
    ("scenario: nowhere\ngrid:\n  avatar.mass: [1.0]\n", "scenario", "no scenario"),
    ("scenario: hang_still\nduration: -2\ngrid:\n  avatar.mass: [1.0]\n", "duration", "minimum"),
    ("scenario: hang_still\ngrid:\n  rope.min_length: [1.0, 10.0]\n  rope.max_length: [5.0, 20.0]\n", "grid",
     "must not exceed"),
    ("scenario: hang_still\ngrid:\n  level: [a.tmx]\n", "grid.level", "ROS node setting"),
])
def test_bad_specs_fail_before_any_run_naming_the_field(tmp_path, text, field, words):
    p = write_spec(tmp_path, text)
    with pytest.raises(SpecError) as e:
        load_spec(str(p))
    assert e.value.field == field and words in str(e.value)
    if field not in ("grid.rope.bogus", "grid.avatar.mass[1]", "zip"):
        return  # the command line once per kind of check is enough
    out = tmp_path / "out"
    r = subprocess.run([PY, "-m", "rope_sim.sweep", str(p), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and str(p) in r.stderr and field in r.stderr
    assert not out.exists()  # nothing written


def test_dry_run_lists_runs_and_writes_nothing(tmp_path):
    p = tiny(tmp_path)
    out = tmp_path / "out"
    r = subprocess.run([PY, "-m", "rope_sim.sweep", str(p), "--out", str(out), "--dry-run"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ids = [r.id for r in load_spec(str(p)).runs]
    assert [line.split()[0] for line in r.stdout.splitlines()] == ids
    assert "4 runs" in r.stderr and not out.exists()


# --- runs, the table, determinism and resume ---------------------------------------------------
def test_pool_matches_serial_and_resume_redoes_only_what_is_missing(tmp_path):
    p = tiny(tmp_path)
    sw = load_spec(str(p))
    a, b = tmp_path / "serial", tmp_path / "pool"
    ra = execute(sw, str(a), workers=1, progress=False)
    rb = execute(sw, str(b), workers=2, progress=False)
    assert ra.ran == rb.ran == 4 and ra.failed == rb.failed == 0
    assert physics(a, sw.axes) == physics(b, sw.axes)
    for run in sw.runs:
        ja, jb = run_json(a, run.id), run_json(b, run.id)
        for key in ("params", "samples", "events", "figures"):
            assert ja[key] == jb[key], key
        assert ja["params"]["avatar.mass"] == run.values["avatar.mass"]
        # the figures agree with the samples they summarise
        fig, last = ja["figures"], ja["samples"][-1]
        assert fig["final_x"] == last["avatar"]["x"] and fig["final_y"] == last["avatar"]["y"]
        assert fig["peak_tension"] >= max(s["rope"]["tension"] for s in ja["samples"])
        assert fig["events"] == len(ja["events"]) and not fig["fault"]
    rows = table(a)
    assert [r["run"] for r in rows] == [r.id for r in sw.runs]
    heavy = {r["avatar.mass"]: float(r["peak_tension"]) for r in rows if r["rope.stiffness"] == "20000.0"}
    assert heavy["8.0"] > heavy["2.0"]
    assert rows[0]["versions"].startswith("python=") and rows[0]["commit"] and float(rows[0]["wall_s"]) > 0
    # resume: nothing to do, finished runs untouched
    before = {f.name: f.stat().st_mtime_ns for f in (a / "runs").iterdir()}
    assert execute(sw, str(a), workers=2, progress=False).ran == 0
    assert {f.name: f.stat().st_mtime_ns for f in (a / "runs").iterdir()} == before
    (a / "runs" / f"{sw.runs[2].id}.json").unlink()
    rep = execute(sw, str(a), workers=2, progress=False)
    assert rep.ran == 1 and physics(a, sw.axes) == physics(b, sw.axes)


def test_run_failures_are_rows_and_the_sweep_goes_on(tmp_path):
    bad = (REPO / "scenarios" / "hang_still.yaml").read_text().replace("anchor: [16.0, 15.04]", "anchor: [16.0, 12.0]")
    (tmp_path / "bad.yaml").write_text(bad.replace("level: default.tmx", f"level: {REPO / 'levels' / 'default.tmx'}"))
    p = write_spec(tmp_path, "scenario: bad.yaml\nduration: 0.2\ngrid:\n  avatar.mass: [2.0, 3.0]\n")
    out = tmp_path / "out"
    rep = execute(load_spec(str(p)), str(out), workers=1, progress=False)
    rows = table(out)
    assert rep.failed == 2 and [r["status"] for r in rows] == ["exception", "exception"]
    assert "not on a block's surface" in rows[0]["error"]
    # the time limit: a long run stopped, a short one finished, in one sweep
    # (a swinging rope for ten minutes: a resting one skips its frames and could finish in time)
    p = write_spec(tmp_path, "scenario: demo_spring\nduration: 600\ngrid:\n  avatar.mass: [2.0]\n", "limit.yaml")
    sw = load_spec(str(p))
    out2 = tmp_path / "out2"
    execute(sw, str(out2), workers=2, progress=False, time_limit=0.05)
    r = table(out2)[0]
    assert r["status"] == "time limit" and "0.05" in r["error"]
    # a resume keeps a failed run unless asked to retry it
    assert execute(sw, str(out2), workers=1, progress=False).ran == 0
    rep = execute(sw, str(out2), workers=1, progress=False, retry_failed=True)
    assert rep.ran == 1 and table(out2)[0]["status"] == "ok"


def test_record_writes_an_rrd_per_run(tmp_path):
    p = write_spec(tmp_path, "scenario: hang_still\nduration: 0.1\nrecord: true\ngrid:\n  avatar.mass: [2.0]\n")
    sw = load_spec(str(p))
    execute(sw, str(tmp_path / "out"), workers=1, progress=False)
    rrd = tmp_path / "out" / "runs" / f"{sw.runs[0].id}.rrd"
    assert rrd.stat().st_size > 100 and rrd.read_bytes()[:4] == b"RRF2"


# --- the generic API ---------------------------------------------------------------------------
def square_or_fail(x):
    if x == 3:
        raise ValueError("three")
    return x * x


def always_die(x):
    if x == 1:
        os._exit(1)
    return x


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_generic_tasks_failures_and_lost_workers(tmp_path, monkeypatch, method):
    from rope_sim.sweep import pool

    monkeypatch.setattr(pool, "start_method", lambda: method)
    outs = run_all(square_or_fail, range(6), workers=2, progress=False)
    assert [o.value for o in outs if o.ok] == [0, 1, 4, 16, 25]
    assert not outs[3].ok and outs[3].error == "exception: ValueError: three"
    marker = str(tmp_path / "died")
    outs = run_all(die_once, [(x, marker, 2) for x in range(12)], workers=2, progress=False)
    assert all(o.ok for o in outs) and [o.value for o in outs] == [100 + x for x in range(12)]
    assert os.path.exists(marker)  # its worker died; it ran again
    # only the run the worker died under counts as lost, not the next one it held
    assert [o.lost for o in outs] == [0, 0, 1] + [0] * 9
    outs = run_all(always_die, range(3), workers=2, progress=False)
    assert [o.ok for o in outs] == [True, False, True] and outs[1].lost == 3
    assert outs[1].error.startswith("worker lost")


def test_the_pool_forks_only_a_process_without_other_threads():
    import threading

    from rope_sim.sweep import pool

    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert pool.start_method() == "spawn"  # a fork would copy no other thread, but their locks
    finally:
        stop.set()
        t.join()
    if threading.active_count() == 1 and not any(m in sys.modules for m in pool.NATIVE_THREADS):
        assert pool.start_method() == "fork"


def test_the_pool_spawns_once_a_library_with_native_threads_is_loaded(monkeypatch):
    import threading
    import types

    from rope_sim.sweep import pool

    monkeypatch.setattr(threading, "active_count", lambda: 1)
    for name in pool.NATIVE_THREADS:
        monkeypatch.delitem(sys.modules, name, raising=False)
    assert pool.start_method() == "fork"
    monkeypatch.setitem(sys.modules, "rerun", types.ModuleType("rerun"))  # rerun's threads are native
    assert pool.start_method() == "spawn"


def _die_at_start(conn):
    os._exit(3)


def test_workers_that_die_before_they_start_stop_the_sweep_with_an_error(monkeypatch):
    from rope_sim.sweep import pool

    monkeypatch.setattr(pool, "_serve", _die_at_start)
    with pytest.raises(RuntimeError, match="die before they start .*exit code 3"):
        list(pool.run_pool(square_or_fail, range(4), 2, None, method="fork"))


def test_dask_chunks_cover_every_run_in_order_and_shrink_to_single_runs():
    from rope_sim.sweep.dask_backend import MAX_CHUNK, chunks

    for n, threads in ((1, 1), (7, 2), (1000, 2), (333, 8)):
        cs = chunks(n, threads)
        assert [i for c in cs for i in c] == list(range(n))
        assert all(1 <= len(c) <= MAX_CHUNK for c in cs)
        assert len(cs[-1]) == 1 and [len(c) for c in cs] == sorted((len(c) for c in cs), reverse=True)
    assert max(len(c) for c in chunks(1000, 2)) == MAX_CHUNK  # a big sweep does batch its runs


def test_a_run_that_ignores_its_time_limit_is_killed(monkeypatch):
    from rope_sim.sweep import pool

    monkeypatch.setattr(pool, "KILL_GRACE", 0.5)
    outs = run_all(stuck_at_1, range(3), workers=2, progress=False, time_limit=0.3)
    assert [o.ok for o in outs] == [True, False, True]
    assert outs[1].error.startswith("time limit: killed")


SEEN = []


def note(x):
    SEEN.append(x)
    return -x


def test_longest_first_starts_the_costliest_and_keeps_the_items_order():
    SEEN.clear()
    outs = run_all(note, [3, 1, 4, 1, 5], workers=1, progress=False, longest_first=lambda x: x)
    assert SEEN == [5, 4, 3, 1, 1] and [o.value for o in outs] == [-3, -1, -4, -1, -5]


def test_progress_bar_only_on_a_terminal(capsys, monkeypatch):
    list(run_tasks(square_or_fail, [1, 2], workers=1))
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    list(run_tasks(square_or_fail, [1, 2], workers=1))
    assert "sweep:" in capsys.readouterr().err  # a tqdm bar
    import threading

    from rope_sim.sweep.runner import _bar

    before = threading.active_count()
    bar = _bar(3, "sweep")
    try:
        assert threading.active_count() == before  # no monitor thread: the pool may still fork
    finally:
        bar.close()


# --- a worker killed mid-sweep, then the sweep itself killed and resumed ----------------------
def _wait_for_runs(folder: Path, n: int, proc, timeout=120.0) -> None:
    t0 = time.monotonic()
    while len(list(folder.glob("runs/*.json"))) < n:
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        assert time.monotonic() - t0 < timeout
        time.sleep(0.02)


def _pool_workers(pid: int) -> list:
    """The sweep's worker processes: its children, forked or spawned (not multiprocessing's
    resource tracker)."""
    import psutil

    return [c for c in psutil.Process(pid).children() if "resource_tracker" not in " ".join(c.cmdline())]


def test_killed_worker_and_killed_sweep_lose_nothing_and_resume_to_the_same_table(tmp_path):
    p = write_spec(tmp_path, "scenario: hang_still\nduration: 0.6\ngrid:\n  avatar.mass: [2.0, 3.0, 4.0, 5.0]\n"
                             "  rope.stiffness: [1e3, 2.0e4, 1e5]\n")
    sw = load_spec(str(p))
    ref = tmp_path / "ref"
    execute(sw, str(ref), workers=2, progress=False)
    out = tmp_path / "out"
    cmd = [PY, "-m", "rope_sim.sweep", str(p), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for_runs(out, 2, proc)
    done = {f.name: f.read_bytes() for f in (out / "runs").glob("*.json")}
    _pool_workers(proc.pid)[0].send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert all((out / "runs" / name).read_bytes() == data for name, data in done.items())  # nothing lost
    assert [r["status"] for r in table(out)] == ["ok"] * len(sw.runs)  # retried, not failed
    assert physics(out, sw.axes) == physics(ref, sw.axes)
    # now the sweep process itself, killed mid-way, and resumed
    out2 = tmp_path / "out2"
    proc = subprocess.Popen([*cmd[:5], str(out2), *cmd[6:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for_runs(out2, 3, proc)
    workers = _pool_workers(proc.pid)
    proc.kill()
    proc.wait()
    import psutil

    for w in workers:  # orphans of the killed sweep (they end by themselves once their runs are done)
        try:
            w.kill()
        except psutil.NoSuchProcess:
            pass
    n_done = len(list((out2 / "runs").glob("*.json")))
    assert 3 <= n_done < len(sw.runs)
    rep = execute(sw, str(out2), workers=2, progress=False)
    assert rep.skipped == n_done and rep.ran == len(sw.runs) - n_done
    assert physics(out2, sw.axes) == physics(ref, sw.axes)


# --- Dask -----------------------------------------------------------------------------------
def test_dask_on_loopback_same_table_and_a_killed_worker_is_retried(tmp_path):
    import psutil
    from rope_sim.sweep.cluster import LoopbackCluster

    p = write_spec(tmp_path, "scenario: hang_still\nduration: 0.6\ngrid:\n  avatar.mass: [2.0, 3.0, 4.0, 5.0]\n"
                             "  rope.stiffness: [1e3, 2.0e4]\n")
    sw = load_spec(str(p))
    ref = tmp_path / "ref"
    execute(sw, str(ref), workers=1, progress=False)
    with LoopbackCluster(2) as cluster:
        assert cluster.address.startswith("tcp://127.0.0.1:")
        pids = cluster.pids()
        assert len(pids) >= 5  # scheduler, 2 nannies, 2 worker processes
        sockets = [c for pid in pids for c in psutil.Process(pid).net_connections("inet")]
        listening = [c for c in sockets if c.status == psutil.CONN_LISTEN]
        assert len(listening) >= 5  # scheduler, its HTTP server, nannies, workers
        assert {c.laddr.ip for c in sockets} == {"127.0.0.1"}, sockets  # listening, UDP and connections alike
        out = tmp_path / "dask"
        rep = execute(sw, str(out), scheduler=cluster.address, progress=False)
        assert rep.ran == len(sw.runs) and rep.workers == 2
        assert physics(out, sw.axes) == physics(ref, sw.axes)
        # a sweep big enough to go in chunks of several runs: the same table as serial
        big = load_spec(str(write_spec(tmp_path, "scenario: hang_still\nduration: 0.1\ngrid:\n  avatar.mass: ["
                                       + ", ".join(f"{2 + k / 4:g}" for k in range(24)) + "]\n"
                                       "  rope.stiffness: [1e3, 2.0e4]\n", "big.yaml")))
        execute(big, str(tmp_path / "big_ref"), workers=1, progress=False)
        execute(big, str(tmp_path / "big"), scheduler=cluster.address, progress=False)
        assert physics(tmp_path / "big", big.axes) == physics(tmp_path / "big_ref", big.axes)
        # the time limit holds in Dask's worker threads too (checked at every step)
        lim = load_spec(str(write_spec(tmp_path, "scenario: demo_spring\nduration: 600\ngrid:\n  avatar.mass: [2.0]\n",
                                       "l.yaml")))
        execute(lim, str(tmp_path / "lim"), scheduler=cluster.address, progress=False, time_limit=0.05)
        assert table(tmp_path / "lim")[0]["status"] == "time limit"
        # kill a worker process (its nanny starts another) in the middle of a second sweep
        out2 = tmp_path / "dask2"
        code = (f"from rope_sim.sweep import load_spec, execute; "
                f"execute(load_spec({str(p)!r}), {str(out2)!r}, scheduler={cluster.address!r}, progress=False)")
        proc = subprocess.Popen([PY, "-c", code], stderr=subprocess.PIPE)
        _wait_for_runs(out2, 1, proc)
        nanny = psutil.Process(cluster.workers[0].pid)
        victims = [c for c in nanny.children(recursive=True) if "spawn_main" in " ".join(c.cmdline())]
        victims[0].kill()
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        assert [r["status"] for r in table(out2)] == ["ok"] * len(sw.runs)
        assert physics(out2, sw.axes) == physics(ref, sw.axes)


# --- the benchmarks through the runner ------------------------------------------------------
def test_stability_grid_in_parallel_gives_the_serial_verdicts():
    from rope_sim.bench import stability as S

    jobs = [(e, c) for e in ("spring", "rigid", "explicit") for c in S.cells(True)]
    serial = S.grid_results(jobs, 1.0, quiet=True, workers=1)
    pooled = S.grid_results(jobs, 1.0, quiet=True, workers=2)
    keys = ("mark", "why", "max_stretch", "frames")
    assert list(serial) == list(pooled)
    assert [[r[k] for k in keys] for r in serial.values()] == [[r[k] for k in keys] for r in pooled.values()]
    assert {r["mark"] for r in serial.values()} >= {"stable", "exploded"}  # the verdicts are not all alike


def test_accuracy_errors_in_parallel_equal_the_serial_errors():
    from rope_sim.bench import accuracy as A

    jobs = A.plan(True, ["hooke"])
    serial = A.error_rows(jobs, True, quiet=True, workers=1)
    pooled = A.error_rows(jobs, True, quiet=True, workers=2)
    keys = ("case", "model", "engine", "rate", "substeps", "iterations", "error", "value", "reference", "failed")
    assert [[r.get(k) for k in keys] for r in serial] == [[r.get(k) for k in keys] for r in pooled]
    # distinct jobs, so equal lists mean no rows were mixed up (two settings of ours now both reach
    # the same rounding-level Hooke error, so the errors alone need not differ)
    assert len({(r["engine"], r["rate"], r["substeps"], r["iterations"]) for r in serial}) == len(serial)
    # the full rows: errors from the pool, each cost timed serially afterwards
    rows = A.measure(jobs[:2], True, quiet=True, workers=2)
    assert [r["error"] for r in rows] == [r["error"] for r in serial[:2]]
    assert all(0 < r["cost"] < float("inf") for r in rows)


def test_the_benchmark_compares_tables_with_a_nan_equal_to_a_nan():
    from rope_sim.bench.sweepbench import same_values

    nan = float("nan")
    assert same_values([[1.0, nan, "x"]], [[1.0, float("nan"), "x"]])  # a failed run's NaN, pickled back
    assert not same_values([[1.0, nan]], [[1.0, 2.0]])
    assert not same_values([[1.0]], [[1.0 + 1e-16 * 4]])
