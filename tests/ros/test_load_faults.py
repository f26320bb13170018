"""Load, faults and soak (issue 7).

- Load (``ros``, ``slow``): one sim process; the test floods /cmd_vel (aiming for 10 kHz for 10 s)
  while it fires and releases the rope 1000 times; the sim keeps stepping (real-time factor from
  /diagnostics and /clock), leaks no bodies (/diagnostics counts back at baseline) and its RSS
  grows by less than 30 MB.
- Faults, pure core: a numerical blow-up of each rope model (explicit spring with huge stiffness;
  NaN injected into a rope body or the avatar) removes the rope with a ``rope_fault`` event and the
  world stays finite with its body count at baseline.
- Faults, sim process: an unwritable ``record.path`` is reported at start and the sim runs on
  (/clock advances); a live viewer that goes away (a headless ``rerun --serve-grpc`` killed, or a
  port nobody listens on) does not stop the sim; SIGINT/SIGTERM at random moments shut it down
  with status 0 and no traceback; an out-of-range ParameterType byte in a SetParameters request.
- Soak: ``python -m rope_sim.tools.soak --quick`` (flat memory and counts, no drift at rest).

The measured numbers are printed (``pytest -s``) and summarised in docs/reliability.md.
Every loop is bounded and stops by itself; everything stays on 127.0.0.1.

The ROS harness is tests/ros_probe.py (also used by tests/ros/test_ros_sim.py and
tests/fuzz/test_fuzz.py).
"""
from __future__ import annotations

import json
import math
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_probe import (Probe, RunningSim, clock_advances, clock_s, next_domain, read, sim_env, start_sim,
                       stop, wait_running)

WAIT = 20.0  # s: bounds every wait (only how long a failure takes; nothing asserts on it)


# =================================================================================================
# Load
# =================================================================================================

FLOOD_HZ = 10_000.0
FLOOD_S = 10.0
FIRE_RELEASE_CALLS = 1000  # fire + release calls in total (500 cycles)
RSS_GROWTH_LIMIT = 30e6  # bytes


@pytest.mark.ros
@pytest.mark.slow
def test_flood_cmd_vel_and_fire_release_1000_times(tmp_path):
    psutil = pytest.importorskip("psutil")
    from geometry_msgs.msg import Twist
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    sim = RunningSim(tmp_path, "-p", "input.timeout:=1.0")
    p = sim.probe
    try:
        proc = psutil.Process(sim.proc.pid)
        base = p.diagnostics()
        baseline = {k: int(base[k]) for k in ("bodies", "shapes", "constraints")}
        assert base["rope"] == "none"
        # Warm up one fire/release cycle (first rope: lazy imports, numpy buffers) before the RSS mark.
        pub = p.publisher("/cmd_vel", Twist)
        up = Twist()
        up.linear.y = 1.0
        for _ in range(5):
            pub.publish(up)
            p.spin_for(0.05)
        assert p.trigger("/rope/fire").success
        assert p.trigger("/rope/release").success
        p.spin_for(0.5)
        rss0 = proc.memory_info().rss

        clock = p.listen("/clock", Clock)
        fire = p.client(Trigger, "/rope/fire")
        release = p.client(Trigger, "/rope/release")
        sent = calls = fired_ok = released_ok = 0
        pending = None  # (kind, future)
        msg = Twist()
        rtfs = []
        from diagnostic_msgs.msg import DiagnosticArray

        diags = p.listen("/diagnostics", DiagnosticArray)
        p.spin_for(0.1)
        sim_t0 = clock_s(clock[-1]) if clock else 0.0
        t_start = time.monotonic()
        t_end = t_start + FLOOD_S
        period = 1.0 / FLOOD_HZ
        next_send = t_start
        k = 0
        # One loop, bounded by time and by the call count: publish on schedule (never faster than
        # FLOOD_HZ, catching up in bursts of at most 50), keep one fire/release call in flight.
        while True:
            now = time.monotonic()
            if now >= t_end and calls >= FIRE_RELEASE_CALLS and pending is None:
                break
            if now > t_end + 60.0:  # hard stop: the service stopped answering
                break
            burst = 0
            while now < t_end and next_send <= now and burst < 50:
                k += 1
                msg.linear.x = 0.3 * math.sin(k * 1e-3)
                msg.linear.y = 1.0 if (k // 5000) % 2 == 0 else -1.0  # aim up, reel out / in
                pub.publish(msg)
                sent += 1
                next_send += period
                burst += 1
            if pending is not None and pending[1].done():
                res = pending[1].result()
                if pending[0] == "fire":
                    fired_ok += bool(res.success)
                else:
                    released_ok += bool(res.success)
                pending = None
            if pending is None and calls < FIRE_RELEASE_CALLS:
                kind = "fire" if calls % 2 == 0 else "release"
                pending = (kind, (fire if kind == "fire" else release).call_async(Trigger.Request()))
                calls += 1
            p.executor.spin_once(timeout_sec=0)
        flood_wall = min(time.monotonic(), t_end) - t_start
        total_wall = time.monotonic() - t_start
        p.spin_for(0.3)
        assert sim.proc.poll() is None, sim.log()
        sim_t1 = clock_s(clock[-1])
        rtfs = [float({kv.key: kv.value for kv in d.status[0].values}["rtf"]) for d in diags]
        # final release, then the counts must be back at the baseline
        p.trigger("/rope/release")
        p.spin_for(1.2)
        after = p.diagnostics()
        p.spin_for(1.0)
        rss1 = proc.memory_info().rss
        sim_dt, wall_dt = clock_advances(p, 0.5)
    finally:
        code = sim.close()
    achieved = sent / flood_wall
    report = {
        "cmd_vel_sent": sent, "flood_wall_s": round(flood_wall, 2), "cmd_vel_rate_hz": round(achieved),
        "fire_release_calls": calls, "fire_ok": fired_ok, "release_ok": released_ok,
        "total_wall_s": round(total_wall, 2), "rtf_overall": round((sim_t1 - sim_t0) / total_wall, 3),
        "rtf_diagnostics_min": round(min(rtfs), 3) if rtfs else None,
        "rtf_diagnostics_mean": round(float(np.mean(rtfs)), 3) if rtfs else None,
        "rss_before_mb": round(rss0 / 1e6, 1), "rss_after_mb": round(rss1 / 1e6, 1),
        "counts_baseline": baseline, "counts_after": {k: int(after[k]) for k in baseline},
    }
    print("\nLOAD", json.dumps(report))
    assert calls == FIRE_RELEASE_CALLS and fired_ok > 0 and released_ok > 0, report
    assert sim_t1 > sim_t0 and sim_dt > 0, report  # it kept stepping through and after the flood
    assert after["rope"] == "none"
    assert {k: int(after[k]) for k in baseline} == baseline, report  # no leaked bodies/shapes
    assert rss1 - rss0 < RSS_GROWTH_LIMIT, report
    assert code == 0, sim.log()
    assert "Traceback" not in sim.log()


# =================================================================================================
# Faults in the pure core
# =================================================================================================

def _world(**params):
    from rope_sim.core.level import load_level
    from rope_sim.core.world import World
    from rope_sim.paths import find_level

    return World(load_level(find_level("default")), params)


def _fire_up(world):
    world.set_input(0.0, 1.0)
    res = world.fire()
    assert res.ok, res.message()
    world.set_input(0.0, 0.0)


def _finite_world(world) -> bool:
    b = world.avatar.body
    vals = [b.position.x, b.position.y, b.velocity.x, b.velocity.y]
    if world.rope is not None:
        vals += list(np.asarray(world.rope.points(), float).ravel())
    return all(math.isfinite(v) for v in vals)


def _run_until_fault(world, frames: int = 240) -> list:
    kinds = []
    for _ in range(frames):
        world.step()
        kinds += [e["kind"] for e in world.pop_events()]
        if "rope_fault" in kinds:
            break
    return kinds


def _assert_recovered(world, kinds):
    assert "rope_fault" in kinds, kinds
    assert world.rope is None
    assert world.counts() == world.baseline_counts  # the rope's bodies and shapes are gone
    for _ in range(120):  # and the world goes on, finite, and can take a new rope
        world.step()
        assert _finite_world(world)
    world.set_params({"rope.spring_method": "xpbd", "rope.stiffness": 20000.0, "rope.damping": 200.0,
                      "physics.substeps": 4})
    world.reset()
    world.step(30)
    _fire_up(world)
    world.step(30)
    assert _finite_world(world) and world.rope is not None


@pytest.mark.parametrize("stiffness", [1e6, 1e8])
def test_explicit_spring_blow_up_is_a_rope_fault(stiffness):
    world = _world(**{"rope.type": "spring", "rope.spring_method": "explicit", "rope.stiffness": stiffness,
                      "rope.damping": 0.0, "physics.substeps": 1})
    _fire_up(world)
    with np.errstate(all="ignore"):
        kinds = _run_until_fault(world)
    _assert_recovered(world, kinds)


@pytest.mark.parametrize("kind", ["spring", "rigid"])
@pytest.mark.parametrize("what", ["velocity", "position"])
def test_nan_in_a_rope_body_is_a_rope_fault(kind, what):
    world = _world(**{"rope.type": kind})
    _fire_up(world)
    world.step(10)
    body = world.rope.bodies[len(world.rope.bodies) // 2]
    setattr(body, what, (math.nan, math.nan))
    with np.errstate(all="ignore"):
        kinds = _run_until_fault(world, 5)
    _assert_recovered(world, kinds)


@pytest.mark.parametrize("kind", ["spring", "rigid", "straight"])
def test_nan_avatar_velocity_with_a_rope_faults_and_respawns(kind):
    world = _world(**{"rope.type": kind})
    _fire_up(world)
    world.step(10)
    world.avatar.body.velocity = (math.nan, math.inf)
    with np.errstate(all="ignore"):
        kinds = _run_until_fault(world, 5)
    assert "avatar_fault" in kinds and "reset" in kinds
    assert tuple(world.avatar.body.position) == pytest.approx(world.spawn)
    _assert_recovered(world, kinds)


def test_straight_rope_flung_out_of_the_level_is_a_fault():
    world = _world(**{"rope.type": "straight"})
    _fire_up(world)
    world.step(5)
    world.avatar.body.velocity = (1e7, 1e7)  # finite but absurd: leaves the level within a step
    kinds = _run_until_fault(world, 5)
    assert "rope_fault" in kinds or "avatar_fault" in kinds, kinds
    world.step(60)
    assert _finite_world(world)


# =================================================================================================
# Faults of the sim process
# =================================================================================================

@pytest.mark.ros
@pytest.mark.parametrize("where", ["proc", "dir_is_a_file"])
def test_unwritable_record_path_is_reported_and_the_sim_runs_on(where, tmp_path):
    if where == "proc":
        target = "/proc/nope.rrd"
    else:  # a "folder" that is a regular file: unwritable even for root
        blocker = tmp_path / "blocker"
        blocker.write_text("x")
        target = str(blocker / "x.rrd")
    sim = RunningSim(tmp_path, "-p", f"record.path:={target}")
    try:
        sim_dt, _ = clock_advances(sim.probe, 0.5)
        assert sim_dt > 0.1
        assert sim.probe.diagnostics()["recording"] == "false"
    finally:
        code = sim.close()
    log = sim.log()
    assert code == 0, log
    assert "Traceback" not in log, log
    assert ("not recording to a file" in log or "Rerun recording disabled" in log) and target in log, log
    assert not os.path.exists(target)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the process group (.venv/bin/rerun is a wrapper that runs the real binary as a child)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=10)


def _rerun_bin() -> str | None:
    cand = Path(sys.executable).parent / "rerun"
    return str(cand) if cand.exists() else shutil.which("rerun")


@pytest.mark.ros
@pytest.mark.slow
def test_live_viewer_that_goes_away_does_not_stop_the_sim(tmp_path):
    rerun = _rerun_bin()
    if rerun is None:
        pytest.skip("no rerun executable")
    port = _free_port()
    server_log = open(tmp_path / "rerun.log", "wb")
    server = subprocess.Popen([rerun, "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port),
                               "--server-memory-limit", "64MB"], stdout=server_log, stderr=subprocess.STDOUT,
                              env={**os.environ, "RERUN": "on"}, start_new_session=True)
    server_log.close()
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # until the gRPC port accepts connections
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert server.poll() is None, read(tmp_path / "rerun.log")
            time.sleep(0.1)
        sim = RunningSim(tmp_path, "-p", f"record.live:=rerun+http://127.0.0.1:{port}/proxy")
        try:
            assert sim.probe.diagnostics()["recording"] == "true", sim.log()
            before, _ = clock_advances(sim.probe, 1.0)
            _kill_group(server)  # the viewer side vanishes without a goodbye
            sim.probe.spin_for(2.0)
            after, wall = clock_advances(sim.probe, 2.0)
            assert sim.proc.poll() is None, sim.log()
            assert after > 0.5 * wall, (after, wall)  # still stepping at a real-time pace
        finally:
            code = sim.close()
    finally:
        _kill_group(server)
    log = sim.log()
    print(f"\nLIVE viewer killed: sim {after:.2f} s in {wall:.2f} s wall afterwards, exit {code}")
    assert code == 0 and "Traceback" not in log, log


@pytest.mark.ros
@pytest.mark.slow
def test_live_viewer_port_where_nothing_listens(tmp_path):
    """The sim steps at real time with an unreachable viewer, and SIGINT must still end it."""
    port = _free_port()
    sim = RunningSim(tmp_path, "-p", f"record.live:=rerun+http://127.0.0.1:{port}/proxy")
    try:
        sim_dt, wall = clock_advances(sim.probe, 1.5)
        assert sim_dt > 0.5 * wall
    finally:
        sim.probe.close()
        t0 = time.monotonic()
        code = stop(sim.proc, signal.SIGINT, timeout=12.0)
        shutdown = time.monotonic() - t0
    print(f"\nLIVE viewer unreachable: {sim_dt:.2f} s simulated in {wall:.2f} s; SIGINT -> exit {code} "
          f"after {shutdown:.1f} s")
    assert code == 0 and "Traceback" not in sim.log(), sim.log()


@pytest.mark.ros
@pytest.mark.slow
def test_sigint_sigterm_at_random_moments_while_running(tmp_path):
    """Up and running (after the first /clock): a signal at a random moment, 2 x each signal."""
    rng = random.Random(7)
    outcomes = []
    for i, sig in enumerate([signal.SIGINT, signal.SIGTERM] * 2):
        log_path = tmp_path / f"sim{i}.log"
        domain = next_domain()
        proc = start_sim(domain, log_path)
        probe = Probe(domain)
        try:
            wait_running(probe, proc, log_path, n=0)
            probe.spin_for(rng.uniform(0.0, 1.5))
        finally:
            probe.close()
        code = stop(proc, sig)
        log = read(log_path)
        outcomes.append((sig.name, code))
        assert code == 0, (sig.name, code, log)
        assert "Traceback" not in log, log
    print("\nSIGNALS while running:", outcomes)


def _signals_held(pid: int) -> bool:
    """True once the process blocks SIGINT (``SigBlk`` in /proc/PID/status, a hex mask)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    blocked = next((int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigBlk:")), 0)
    return bool(blocked & (1 << (signal.SIGINT - 1)))


@pytest.mark.ros
def test_signal_during_startup_exits_without_traceback(tmp_path):
    """During imports and node construction too (this found a KeyboardInterrupt traceback and exit 1
    in sim.py before its start-up was wrapped; fixed by the sim's owner during issue 7). The delay
    counts from the sim's first statement (when it holds the signals): a signal before that lands
    in Python's own start-up (site, runpy), which no program can handle."""
    outcomes = []
    for i, (sig, delay) in enumerate([(signal.SIGINT, 0.1), (signal.SIGINT, 0.3), (signal.SIGTERM, 0.1),
                                      (signal.SIGINT, 0.6), (signal.SIGTERM, 0.4), (signal.SIGINT, 0.0)]):
        log_path = tmp_path / f"sim{i}.log"
        proc = start_sim(next_domain(), log_path)
        end = time.monotonic() + WAIT
        while not _signals_held(proc.pid) and proc.poll() is None and time.monotonic() < end:
            time.sleep(0.002)
        time.sleep(delay)
        code = stop(proc, sig)
        log = read(log_path)
        outcomes.append((sig.name, delay, code, "Traceback" in log))
    print("\nSIGNALS during startup (signal, delay s, exit, traceback):", outcomes)
    assert all(not tb for *_, tb in outcomes), outcomes
    assert all(code in (0, -signal.SIGTERM) for _, _, code, _ in outcomes), outcomes


@pytest.mark.ros
def test_invalid_parameter_type_byte_does_not_kill_the_sim(tmp_path):
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.msg import ParameterValue
    from rcl_interfaces.srv import SetParameters

    sim = RunningSim(tmp_path)
    try:
        req = SetParameters.Request(parameters=[ParamMsg(name="gravity", value=ParameterValue(type=99))])
        future = sim.probe.client(SetParameters, "/world/set_parameters").call_async(req)
        sim.probe.executor.spin_until_future_complete(future, timeout_sec=3.0)
        sim.probe.spin_for(0.5)
        assert sim.proc.poll() is None, f"sim died:\n{sim.log()}"
        assert sim.probe.get("world", "gravity") == [9.81]
    finally:
        sim.close()


# =================================================================================================
# Soak (quick) and memory
# =================================================================================================

_MEMORY_SCRIPT = """
import sys
from rope_sim.core.level import load_level
from rope_sim.core.world import World
from rope_sim.paths import find_level
from rope_sim.tools.soak import rss_bytes
world = World(load_level(find_level("default")), {"rope.type": sys.argv[1]})
world.set_input(0.0, 1.0)
assert world.fire().ok
world.set_input(0.0, 0.0)
world.step(600)
rss0 = rss_bytes()
world.step(3000)
assert world.rope is not None
print(rss_bytes() - rss0)
"""


@pytest.mark.parametrize("kind", ["spring", "rigid"])
def test_chain_rope_memory_is_flat(kind):
    """3000 steps with a rope attached in a fresh process (a long-lived pytest heap hides small leaks)."""
    res = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, kind], capture_output=True, text=True,
                         env=sim_env(0), timeout=120)
    assert res.returncode == 0, res.stderr
    growth = int(res.stdout.split()[-1])
    assert growth < 0.4e6, f"RSS grew {growth / 1e6:.2f} MB over 3000 steps with a {kind} rope"


@pytest.mark.slow
def test_soak_quick(tmp_path):
    from rope_sim.tools import soak

    out = tmp_path / "soak.md"
    summary = soak.run(steps=20_000, out=str(out), samples=10, rest_steps=3_000)
    print("\nSOAK quick", json.dumps({k: summary[k] for k in (
        "steps", "wall_s", "steps_per_s", "fires", "attached", "releases", "faults", "rss_growth_mb",
        "rest_drift_m")}))
    assert summary["steps"] >= 20_000
    assert summary["attached"] > 10 and summary["releases"] > 10
    assert summary["faults"] == 0
    counts = summary["counts_at_release"]
    assert all(c == summary["baseline_counts"] for c in counts), counts  # nothing accumulates
    assert summary["rest_drift_m"] < 1e-6
    assert summary["rss_growth_mb"] < 20.0
    assert out.exists() and "steps" in out.read_text()
