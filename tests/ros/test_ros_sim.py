"""Tests of the ``sim`` executable (/world and /rope in one process) and its adapters.

The first part needs no ROS graph: the parameter file against the table, descriptors, message
conversions and the SimSession's pacing, watchdog and input checks. The second part starts
``python -m rope_sim.sim`` as a subprocess over real DDS on the loopback and talks to it with the
rclpy client APIs ``ros2 param`` / ``ros2 service`` / ``ros2 topic`` use. One sim process serves
the module (its own ROS domain); tests that need a known state call /world/reset first. Tests that
stop the process start their own. Waits are generous; no assertion is about wall time.
"""
from __future__ import annotations

import ipaddress

import json
import math
import re
import signal
import time

import numpy as np
import pytest
from ros_probe import REPO, Probe, RunningSim, start_sim, stop, wait_running

from rope_sim.adapters.ros import params_bridge as PB
from rope_sim.adapters.ros.inputs import InputWatchdog, check_twist, joy_input, twist_input
from rope_sim.adapters.ros.pacing import MAX_CATCHUP_S, MAX_CATCHUP_STEPS
from rope_sim.adapters.ros.session import SimSession
from rope_sim.adapters.ros.sim_core import check_live_spec, check_record_path
from rope_sim.core import params as P
from rope_sim.core.level import Level, load_level
from rope_sim.paths import find_level

CONFIG = REPO / "config" / "rope_sim.yaml"
SPAWN = (8.0, 0.94)
DT = 1.0 / 60.0
WAIT = 20.0  # s: upper bound of every wait for the sim (only bounds how long a failure takes)


# =================================================================================================
# No ROS graph
# =================================================================================================

def test_committed_parameter_file_matches_the_table():
    assert CONFIG.read_text(encoding="utf-8") == PB.yaml_text(), (
        "config/rope_sim.yaml is stale: run "
        "python -m rope_sim.adapters.ros.params_bridge --write config/rope_sim.yaml")


def test_parameter_file_holds_every_row_under_its_node_with_the_right_type():
    yaml = pytest.importorskip("yaml")
    doc = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))

    def flat(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, prefix + k + ".")
            else:
                yield prefix + k, v

    for node in PB.NODE_NAMES:
        values = dict(flat(doc[node]["ros__parameters"]))
        assert set(values) == {s.name for s in P.PARAMS if s.node == node}
        for name, value in values.items():
            spec = P.SPECS[name]
            assert type(value) is spec.type, name  # 5.0 not 5 for doubles: ROS types are strict
            assert value == spec.default, name


def test_descriptors_carry_ranges_units_and_applies():
    g = PB.descriptor_for(P.SPECS["gravity"])
    assert g.floating_point_range[0].from_value == 0.0 and g.floating_point_range[0].to_value == 100.0
    assert g.floating_point_range[0].step == 0.0 and not g.read_only
    assert "m/s²" in g.description and "live" in g.description
    r = PB.descriptor_for(P.SPECS["physics.rate"])
    assert (r.integer_range[0].from_value, r.integer_range[0].to_value, r.integer_range[0].step) == (10, 1000, 1)
    t = PB.descriptor_for(P.SPECS["rope.type"])
    assert "spring, rigid, straight" in t.description and "next rope" in t.description
    assert not t.floating_point_range and not t.integer_range
    assert {s.name for s in PB.specs_for("rope")} == {s.name for s in P.PARAMS if s.node == "rope"}


def test_param_guard_is_all_or_nothing_with_reasons():
    applied = []
    values = {s.name: s.default for s in PB.specs_for("rope")}
    guard = PB.ParamGuard("rope", lambda: values, applied.append)
    assert guard.check({"rope.min_length": 50.0})[1].startswith("parameter 'rope.min_length'")
    assert "maximum" in guard.check({"rope.stiffness": 1e12})[1]
    assert "one of" in guard.check({"rope.type": "wobbly"})[1]
    assert guard.check({"rope.min_length": 50.0, "rope.max_length": 60.0}) == (
        {"rope.min_length": 50.0, "rope.max_length": 60.0}, None)
    assert applied == []
    assert PB.coerce_for_ros(P.SPECS["gravity"], 5) == 5.0 and isinstance(
        PB.coerce_for_ros(P.SPECS["gravity"], 5), float)
    assert PB.coerce_for_ros(P.SPECS["physics.rate"], 30.0) == 30
    assert PB.coerce_for_ros(P.SPECS["physics.rate"], 30.5) == 30.5  # left for the type check


def test_occupancy_grid_rows_run_from_the_bottom():
    from rope_sim.adapters.ros.messages import occupancy_grid_msg

    solid = np.zeros((4, 5), bool)
    solid[0, :] = True  # floor (bottom row)
    solid[3, 4] = True  # one tile in the top-right corner
    level = Level.from_grid(solid, 0.5, (1.25, 0.75))
    msg = occupancy_grid_msg(level)
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (5, 4, 0.5)
    assert (msg.info.origin.position.x, msg.info.origin.position.y) == (0.0, 0.0)
    data = np.array(msg.data).reshape(4, 5)
    assert data[0].tolist() == [100] * 5  # first row of data = bottom row (y in 0..0.5 m)
    assert data[3, 4] == 100 and data[3, :4].tolist() == [0] * 4
    assert msg.header.frame_id == "world"


def test_messages_of_a_world_with_and_without_rope():
    from rope_sim.adapters.ros import messages as M
    from rope_sim.core.world import World

    world = World(load_level(find_level("default")))
    length, rest, tension = M.rope_scalars(world)
    assert math.isnan(length) and math.isnan(rest) and tension == 0.0
    assert M.rope_path_msg(world, 0.0).poses == []
    kinds = {m.ns: m.action for m in M.dynamic_markers_msg(world, 0.0).markers}
    assert kinds["rope"] == kinds["aim"] == 2  # DELETE
    world.set_input(0.0, 1.0)
    assert world.fire().ok
    world.step()
    path = M.rope_path_msg(world, world.t)
    assert len(path.poses) >= 2
    assert path.poses[0].pose.position.y == pytest.approx(8.32, abs=0.02)  # anchor first
    assert path.poses[-1].pose.position.x == pytest.approx(world.avatar.body.position.x)
    markers = {m.ns: m for m in M.dynamic_markers_msg(world, world.t).markers}
    assert markers["rope"].type == markers["aim"].type == 4  # LINE_STRIP
    assert markers["aim"].color.b > 0.9  # the blue aim line right after a fire
    odom = M.odometry_msg(world, world.t)
    assert (odom.header.frame_id, odom.child_frame_id) == ("world", "avatar")
    events = world.pop_events()
    decoded = [json.loads(M.event_json(e)) for e in events]
    assert any(e["kind"] == "rope_attached" for e in decoded)
    assert json.loads(M.event_json({"t": 0.0, "kind": "x", "v": np.float64("nan")}))["v"] is None
    assert M.time_msg(1.5).sec == 1 and M.time_msg(1.5).nanosec == 500_000_000


def test_input_checks():
    assert check_twist(0.5, -1.0, 0.0) is None
    assert "non-finite" in check_twist(float("nan"), 0.0, 0.0)
    assert "out of range" in check_twist(0.0, 5e3, 0.0)
    mapping = {s.name: s.default for s in P.PARAMS if s.name.startswith("joy.")}
    # joy.scale_x defaults to -1 (the joy driver reports left as +1; changed on purpose, issue 15)
    assert joy_input([0.5, -1.0], [0, 1, 0], mapping) == (-0.5, -1.0, False, True, False)
    assert "axes" in joy_input([0.5], [0, 1, 0], mapping)
    assert "buttons" in joy_input([0.5, 0.0], [1], mapping)
    assert "non-finite" in joy_input([float("inf"), 0.0], [0, 0, 0], mapping)


def test_watchdog_zeroes_stale_sources_and_sums_fresh_ones():
    w = InputWatchdog(0.5)
    w.update("cmd_vel", 1.0, 0.0, False, now=10.0)
    w.update("joy", 0.5, 1.0, True, now=10.2)
    assert w.held(10.3) == (1.0, 1.0, True)  # summed and clipped
    assert w.held(10.6) == (0.5, 1.0, True)  # cmd_vel is stale
    assert w.held(11.0) == (0.0, 0.0, False)


def _core(**values) -> SimSession:
    clock = [100.0]
    core = SimSession(load_level(find_level("default")), values, wall=lambda: clock[0])
    core.fake_clock = clock
    return core


def test_pacing_runs_fixed_steps_and_drops_a_backlog():
    core = _core()
    assert core.tick(100.0) == 1  # first tick
    assert core.tick(100.0 + DT) == 1
    assert core.tick(100.0 + 2 * DT + 0.3 * DT) == 1  # jitter does not add a step
    assert core.tick(100.0 + 4 * DT) == 2  # a late tick catches up
    assert core.tick(100.0 + 4 * DT + 10.0) == MAX_CATCHUP_STEPS  # far behind: no spiral
    assert core.skipped_steps > 500
    assert core.tick(100.0 + 5 * DT + 10.0) == 1  # and the backlog is gone
    assert core.world.steps == 1 + 1 + 1 + 2 + MAX_CATCHUP_STEPS + 1
    assert core.world.t == pytest.approx(core.world.steps * DT)


def test_pause_step_and_input_timeout_in_the_core():
    core = _core(**{"input.timeout": 0.5})
    assert core.step_once().ok is False
    assert core.set_paused(True).ok and core.tick(200.0) == 0
    t0 = core.world.t
    assert core.step_once().ok and core.world.t == pytest.approx(t0 + DT)
    core.on_cmd_vel(1.0, 0.0, 0.0, now=core.fake_clock[0])
    core.step_once()
    assert core.world.move == (1.0, 0.0)
    core.fake_clock[0] += 1.0  # no /cmd_vel for 1 s > input.timeout
    core.step_once()
    assert core.world.move == (0.0, 0.0)
    assert core.release().message == "no rope"


def test_pacer_owes_the_wall_clock_steps_exactly_over_irregular_ticks():
    from rope_sim.adapters.ros.pacing import Pacer

    rng = np.random.default_rng(3)
    pacer = Pacer(lambda: 60.0, lambda: False)
    now, total = 50.0, pacer.steps_due(50.0)  # the first tick runs one step
    for gap in rng.uniform(0.2, 2.6, 3000) / 60.0:  # early, late, never beyond the catch-up window
        now += gap
        n = pacer.steps_due(now)
        assert 0 <= n <= 3
        total += n
    assert abs(total - 1 - (now - 50.0) * 60.0) <= 0.5  # nothing lost or invented over 3000 ticks
    assert pacer.steps_due(now - 1.0) == 0  # a wall clock that went back owes nothing
    assert pacer.skipped_steps == 0


def test_core_rate_changes_notify_the_timer():
    core = _core()
    calls = []
    core.on_timing.append(lambda: calls.append(core.tick_rate()))
    core.set_params({"sim.real_time_factor": 2.0})
    core.set_params({"physics.rate": 100})
    core.set_params({"gravity": 1.0})  # no timing change
    assert calls == [120.0, 200.0]
    assert core.world.dt == pytest.approx(0.01)
    core.set_params({"physics.rate": 1000, "sim.real_time_factor": 10.0})  # 10 000 steps/s wanted
    # The catch-up window is MAX_CATCHUP_S of wall time (was 4 ticks: changed on purpose, issue 14)
    assert core.tick_rate() == 500.0 and core.max_steps_per_tick() == math.ceil(MAX_CATCHUP_S * 10_000)
    core.tick(200.0)
    assert core.tick(200.0 + 1.0 / 500.0) == 20  # each tick runs 20 steps


def test_a_short_hiccup_costs_no_steps_at_a_high_rate():
    core = _core(**{"physics.rate": 240})
    core.tick(100.0)
    assert core.tick(100.0 + 0.05) == 12  # 50 ms late at 240 Hz: caught up, not dropped
    assert core.skipped_steps == 0
    assert core.tick(100.0 + 0.05 + 1.0) == math.ceil(MAX_CATCHUP_S * 240)  # 1 s: dropped
    assert core.skipped_steps > 200


def test_core_set_params_level_rejection_changes_nothing():
    core = _core()
    world = core.world
    with pytest.raises(ValueError, match="not found"):
        core.set_params({"level": "no_such_level.tmx", "gravity": 3.0})
    assert core.world is world and world.params["gravity"] == 9.81
    core.set_params({"level": "default.tmx", "gravity": 3.0})  # same file: reloads it
    assert core.world is not world and core.world.params["gravity"] == 3.0
    assert core.world.t == world.t  # sim time never jumps back


def test_record_settings_checks(tmp_path):
    assert check_record_path(str(tmp_path / "x.rrd")) is None
    assert "does not exist" in check_record_path(str(tmp_path / "missing" / "x.rrd"))
    assert "directory" in check_record_path(str(tmp_path))
    assert check_live_spec("serve") is None
    assert check_live_spec("rerun+http://127.0.0.1:9876/proxy") is None
    any_address = str(ipaddress.IPv4Address(0))  # the unspecified address: a live target must refuse it
    assert "127.0.0.1" in check_live_spec(f"rerun+http://{any_address}:9876/proxy")
    assert check_live_spec("yes") is not None


def test_step_stats_report_cpu_share_and_real_time_factor():
    from rope_sim.adapters.ros.step_stats import StepStats

    cpu = [10.0]
    stats = StepStats(now=100.0, sim_t=0.0, cpu=lambda: cpu[0])
    for took in (0.001, 0.003):
        stats.add(took)
    cpu[0] += 0.25  # a quarter of a core over the 1 s below
    report = stats.report(now=101.0, sim_t=2.0)
    assert report == pytest.approx({"step_time_mean_ms": 2.0, "step_time_max_ms": 3.0, "rtf": 2.0,
                                    "cpu_percent": 25.0})
    assert stats.report(now=102.0, sim_t=3.0)["step_time_mean_ms"] == 0.0  # a new interval


def test_kernel_warm_up_hook_warms_every_kind_in_order_and_survives_a_failure(monkeypatch):
    from rope_sim import sim as sim_main
    from rope_sim.core import ropes

    class Log:
        def __init__(self):
            self.lines = []

        def warning(self, text, **k):
            self.lines.append(text)

        debug = warning

    assert sim_main._warm_up_order("rigid") == ["rigid", "spring", "straight"]
    log = Log()
    warmed = []

    def warm_up(*kinds, explicit=False):
        warmed.append(kinds[0] if kinds else ("explicit" if explicit else None))
        if kinds == ("straight",):
            raise RuntimeError("no compiler")
        return 0.5

    monkeypatch.setattr(ropes, "warm_up", warm_up)
    sim_main._start_warm_up(["spring", "straight", "rigid"], log).join(WAIT)
    # the next fire's type first, the others, then the explicit spring law; a failure stops none
    assert warmed == ["spring", "straight", "rigid", "explicit"]
    assert any("straight failed" in line and "no compiler" in line for line in log.lines)


# --- input as real drivers send it ----------------------------------------------------------------

#: teleop_twist_keyboard at its defaults (speed 0.5, turn 1.0): key -> (linear x, y, z, angular z)
TELEOP_TWIST_KEYBOARD = {
    "i": (0.5, 0.0, 0.0, 0.0), ",": (-0.5, 0.0, 0.0, 0.0),
    "j": (0.0, 0.0, 0.0, 1.0), "l": (0.0, 0.0, 0.0, -1.0),
    "u": (0.5, 0.0, 0.0, 1.0), "o": (0.5, 0.0, 0.0, -1.0),
    "J": (0.0, 0.5, 0.0, 0.0), "L": (0.0, -0.5, 0.0, 0.0),
    "t": (0.0, 0.0, 0.5, 0.0), "b": (0.0, 0.0, -0.5, 0.0), "k": (0.0, 0.0, 0.0, 0.0),
}


def driver_joy(**pushed):
    """(axes, buttons) as the ROS joy driver sends them for an Xbox-style pad at rest (8 axes,
    triggers at +1, 11 buttons), with ``a<i>=value`` axes pushed. Horizontal axes: +1 is left."""
    axes = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    for name, value in pushed.items():
        axes[int(name[1:])] = float(value)
    return axes, [0] * 11


def test_joy_as_the_driver_sends_it_walks_the_way_the_stick_points():
    core = _core()
    axes, buttons = driver_joy(a0=1.0)  # left stick fully left
    assert core.on_joy(axes, buttons, now=core.fake_clock[0]) == (None, [])
    core.tick(core.fake_clock[0])
    assert core.world.move == (-1.0, 0.0)
    axes, buttons = driver_joy(a0=-1.0, a1=1.0)  # right and up
    core.on_joy(axes, buttons, now=core.fake_clock[0])
    core.tick(core.fake_clock[0] + DT)
    assert core.world.move == (1.0, 1.0)
    core.set_params({"joy.axis_x": 6, "joy.axis_y": 7})  # the D-pad: the same sign as the sticks
    axes, buttons = driver_joy(a6=1.0)
    core.on_joy(axes, buttons, now=core.fake_clock[0])
    core.tick(core.fake_clock[0] + 2 * DT)
    assert core.world.move == (-1.0, 0.0)
    core.set_params({"joy.scale_x": 1.0})  # a driver or remapper that reports right as +1
    core.on_joy(axes, buttons, now=core.fake_clock[0])
    core.tick(core.fake_clock[0] + 3 * DT)
    assert core.world.move == (1.0, 0.0)
    with pytest.raises(P.ParamError, match="joy.scale_x"):
        core.set_params({"joy.scale_x": math.inf})


def test_teleop_twist_keyboard_default_keys_walk_jump_and_aim():
    expected = {"i": (0.5, 0.0, False), ",": (-0.5, 0.0, False), "j": (-1.0, 0.0, False),
                "l": (1.0, 0.0, False), "u": (-0.5, 0.0, False), "o": (1.0, 0.0, False),
                "J": (0.0, 0.5, False), "L": (0.0, -0.5, False), "t": (0.0, 0.0, True),
                "b": (0.0, 0.0, False), "k": (0.0, 0.0, False)}
    for key, (x, y, z, az) in TELEOP_TWIST_KEYBOARD.items():
        core = _core()
        assert core.on_cmd_vel(x, y, z, now=core.fake_clock[0], angular_z=az) is None, key
        core.tick(core.fake_clock[0])
        mx, my = expected[key][:2]
        assert core.world.move == (mx, my), key
        assert core.watchdog.held(core.fake_clock[0])[2] is expected[key][2], key
    assert twist_input(0.0, 0.0, 1.0) == (0.0, 0.0, True)  # our own teleop's jump
    assert "non-finite" in twist_input(0.0, 0.0, 0.0, math.nan)


def test_unpaced_runs_slices_of_steps_and_is_validated():
    t = [100.0]

    def wall():  # every reading advances 1 ms, so a slice ends after UNPACED_SLICE_S
        t[0] += 0.001
        return t[0]

    from rope_sim.adapters.ros.pacing import UNPACED_SLICE_S, UNPACED_TICK_S

    core = SimSession(load_level(find_level("default")), {}, wall=wall)
    calls = []
    core.on_timing.append(lambda: calls.append(core.tick_period()))
    steps = []
    core.on_state.append(lambda events: steps.append(core.world.steps))
    core.set_params({"sim.unpaced": True})
    assert calls == [UNPACED_TICK_S]
    n = core.tick()
    assert n == pytest.approx(UNPACED_SLICE_S / 0.001, abs=2) and n > MAX_CATCHUP_STEPS
    assert steps[-n:] == list(range(1, n + 1))  # every step notified (published)
    stats = core.stats()
    assert stats["unpaced"] is True and stats["rtf_target"] == 0.0 and stats["cpu_percent"] >= 0.0
    core.set_paused(True)
    assert core.tick() == 0
    with pytest.raises(P.ParamError, match="sim.unpaced"):
        core.set_params({"sim.unpaced": 1})
    assert core.unpaced()
    core.set_params({"sim.unpaced": False})
    assert calls[-1] == pytest.approx(DT)


def test_diagnostics_status_paced_and_unpaced():
    from rope_sim.adapters.ros.messages import diagnostics_msg

    behind = diagnostics_msg({"rtf": 0.5, "paused": False, "unpaced": False}, 1.0, 1.0).status[0]
    assert behind.level == behind.WARN and "behind real time" in behind.message
    fast = diagnostics_msg({"rtf": 0.5, "paused": False, "unpaced": True}, 1.0, 1.0).status[0]
    assert fast.level == fast.OK and fast.message.startswith("unpaced")


def test_state_builders_reuse_messages_and_match_fresh_ones():
    from rope_sim.adapters.ros import messages as M
    from rope_sim.adapters.ros.state_msgs import DynamicMarkersBuilder, RopePathBuilder
    from rope_sim.core.world import World

    world = World(load_level(find_level("default")))
    path_b, markers_b = RopePathBuilder(), DynamicMarkersBuilder()
    world.set_input(0.0, 1.0)
    assert world.fire().ok
    for _ in range(30):
        world.step()
        path, markers = path_b.build(world, world.t), markers_b.build(world, world.t)
    assert path is path_b.build(world, world.t)  # the same object, refilled
    assert path == M.rope_path_msg(world, world.t)
    assert markers == M.dynamic_markers_msg(world, world.t)
    assert len(path.poses) >= 2 and path.poses[-1].header.stamp == path.header.stamp
    world.release()
    world.step()
    assert path_b.build(world, world.t).poses == []
    assert {m.ns: m.action for m in markers_b.build(world, world.t).markers}["rope"] == 2  # DELETE


def test_clock_bytes_are_the_serialised_clock_message():
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock

    from rope_sim.adapters.ros import messages as M
    from rope_sim.adapters.ros.state_msgs import clock_cdr

    for t in (0.0, 1 / 60, 12.5, 1234.999999999, 3.0e6 + 0.25, -1.0):
        assert clock_cdr(t) == serialize_message(M.clock_msg(t)), t
        assert deserialize_message(clock_cdr(t), Clock) == M.clock_msg(t)
    assert deserialize_message(clock_cdr(7.25), Clock).clock.nanosec == 250_000_000


# =================================================================================================
# Over DDS: the sim as a subprocess
# =================================================================================================



@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    s = RunningSim(tmp_path_factory.mktemp("sim"), "--params-file", str(CONFIG), "-p", "input.timeout:=1.0")
    try:
        yield s
    finally:
        s.close()


def _clock_t(msg) -> float:
    return msg.clock.sec + msg.clock.nanosec * 1e-9


def _reset(sim: RunningSim) -> None:
    from nav_msgs.msg import Odometry

    p = sim.probe
    p.hold()
    res = p.trigger("/world/reset")
    assert res.success, res.message
    odom = p.listen("/avatar/odom", Odometry)
    assert p.wait_for(lambda: len(odom) > 20)  # settled on the floor at the spawn


def _odom_xy(sim: RunningSim):
    from nav_msgs.msg import Odometry

    odom = sim.probe.listen("/avatar/odom", Odometry)
    assert sim.probe.wait_for(lambda: len(odom) > 0)
    m = odom[-1]
    return m.pose.pose.position.x, m.pose.pose.position.y


@pytest.mark.ros
def test_parameters_are_declared_from_the_table_and_described(sim):
    p = sim.probe
    for node in ("world", "rope"):
        res = p.complete(p.params(node).list_parameters())
        names = set(res.result.names)
        expected = {s.name for s in P.PARAMS if s.node == node}
        assert expected <= names, expected - names
        assert not {s.name for s in P.PARAMS if s.node != node} & names  # each row on one node only
    d = p.complete(p.params("world").describe_parameters(["gravity", "physics.rate"])).descriptors
    assert d[0].floating_point_range[0].from_value == 0.0 and d[0].floating_point_range[0].to_value == 100.0
    assert "m/s²" in d[0].description
    assert d[1].integer_range[0].to_value == 1000 and d[1].integer_range[0].step == 1
    d = p.complete(p.params("rope").describe_parameters(["rope.type"])).descriptors[0]
    assert "Rope model" in d.description and "straight" in d.description and not d.read_only
    # The parameter file loaded: every value is the table's default (input.timeout overridden).
    world_names = [s.name for s in P.PARAMS if s.node == "world"]
    got = dict(zip(world_names, p.get("world", *world_names)))
    assert got.pop("input.timeout") == 1.0
    assert got == {n: P.SPECS[n].default for n in got}


@pytest.mark.ros
def test_set_parameters_accepts_valid_and_rejects_with_reasons(sim):
    p = sim.probe
    (res,) = p.set("world", gravity=5)  # an integer, as `ros2 param set /world gravity 5` sends
    assert res.successful, res.reason
    assert p.get("world", "gravity") == [5.0]
    try:
        for bad, word in ((150.0, "range"), ("heavy", "type")):
            (res,) = p.set("world", gravity=bad)
            assert not res.successful and word in res.reason.lower()
            assert p.get("world", "gravity") == [5.0]
        (res,) = p.set("rope", rope__min_length=50.0)  # cross rule: > rope.max_length (12 m)
        assert not res.successful and "rope.max_length" in res.reason
        assert p.get("rope", "rope.min_length", "rope.max_length") == [1.0, 12.0]
        (res,) = p.set("rope", rope__type="wobbly")
        assert not res.successful and "spring" in res.reason
        assert p.get("rope", "rope.type") == ["spring"]
        (res,) = p.set("world", level="no_such_level.tmx")
        assert not res.successful and "not found" in res.reason
        assert p.get("world", "level") == ["default.tmx"]
    finally:
        (res,) = p.set("world", gravity=9.81)
        assert res.successful


@pytest.mark.ros
def test_clock_advances_and_map_reaches_a_late_subscriber(sim):
    from nav_msgs.msg import OccupancyGrid
    from rosgraph_msgs.msg import Clock

    from rope_sim.adapters.ros.world_node import LATCHED_QOS

    p = sim.probe
    clock = p.listen("/clock", Clock)
    assert p.wait_for(lambda: len(clock) >= 30)
    times = [_clock_t(m) for m in clock]
    assert times[-1] > times[0] and all(b >= a for a, b in zip(times, times[1:]))
    # The map was published once at start; this subscription is created long after.
    grid = p.listen("/map", OccupancyGrid, LATCHED_QOS)
    assert p.wait_for(lambda: len(grid) > 0)
    level = load_level(find_level("default"))
    m = grid[0]
    assert (m.info.width, m.info.height) == (level.solid.shape[1], level.solid.shape[0])
    assert m.info.resolution == pytest.approx(level.tile_size)
    assert m.header.frame_id == "world"
    assert np.array_equal(np.array(m.data).reshape(level.solid.shape) == 100, level.solid)


@pytest.mark.ros
def test_cmd_vel_right_moves_the_avatar_right_and_reset_returns_it(sim):
    _reset(sim)
    p = sim.probe
    x0, y0 = _odom_xy(sim)
    assert (x0, y0) == pytest.approx(SPAWN, abs=0.05)
    p.hold(x=1.0)
    assert p.wait_for(lambda: _odom_xy(sim)[0] > x0 + 1.0)
    p.hold()
    res = p.trigger("/world/reset")
    assert res.success and "8.000" in res.message
    assert p.wait_for(lambda: abs(_odom_xy(sim)[0] - SPAWN[0]) < 0.05)


@pytest.mark.ros
def test_fire_up_attaches_under_the_block_and_release(sim):
    from nav_msgs.msg import Path as PathMsg
    from std_msgs.msg import Float64, String

    _reset(sim)
    p = sim.probe
    path = p.listen("/rope/path", PathMsg)
    length = p.listen("/rope/length", Float64)
    events = p.listen("/events", String)
    p.hold(y=1.0)  # aim up
    p.spin_for(0.3)
    res = p.trigger("/rope/fire")
    p.hold()
    assert res.success, res.message
    m = re.fullmatch(r"attached at \(([-\d.]+), ([-\d.]+)\) m, length ([-\d.]+) m", res.message)
    assert m, res.message
    x, y, L = map(float, m.groups())
    assert (x, y) == pytest.approx((8.0, 8.32), abs=0.05)
    assert L == pytest.approx(7.38, abs=0.1)
    assert p.wait_for(lambda: path and len(path[-1].poses) >= 2)
    assert path[-1].header.frame_id == "world"
    assert path[-1].poses[0].pose.position.y == pytest.approx(8.32, abs=0.05)
    assert p.wait_for(lambda: length and math.isfinite(length[-1].data))
    assert p.wait_for(lambda: any(json.loads(e.data)["kind"] == "rope_attached" for e in events))
    res = p.trigger("/rope/release")
    assert res.success, res.message
    res = p.trigger("/rope/release")
    assert not res.success and res.message == "no rope"
    assert p.wait_for(lambda: path and path[-1].poses == [] and math.isnan(length[-1].data))


@pytest.mark.ros
def test_fire_rejection_reports_the_reason(sim):
    _reset(sim)
    p = sim.probe
    (ok,) = p.set("rope", rope__max_length=3.0)
    assert ok.successful
    try:
        p.hold(y=1.0)
        p.spin_for(0.3)
        res = p.trigger("/rope/fire")
        p.hold()
        assert not res.success and res.message.startswith("rejected: too far"), res.message
    finally:
        (ok,) = p.set("rope", rope__max_length=12.0)
        assert ok.successful


@pytest.mark.ros
def test_joy_fire_button_rising_edge_fires(sim):
    from nav_msgs.msg import Path as PathMsg
    from sensor_msgs.msg import Joy

    from std_msgs.msg import String

    _reset(sim)
    p = sim.probe
    (res,) = p.set("rope", rope__type="rigid")  # applies to the next rope
    assert res.successful
    path = p.listen("/rope/path", PathMsg)
    events = p.listen("/events", String)
    up = Joy(axes=[0.0, 1.0], buttons=[0, 0, 0])
    fire = Joy(axes=[0.0, 1.0], buttons=[0, 1, 0])
    release = Joy(axes=[0.0, 0.0], buttons=[0, 0, 1])
    for msg in (up, up, fire, fire, up):
        p.publish("/joy", msg)
        p.spin_for(0.1)
    assert p.wait_for(lambda: path and len(path[-1].poses) >= 2)
    assert path[-1].poses[0].pose.position.y == pytest.approx(8.32, abs=0.05)
    assert p.wait_for(lambda: any(json.loads(e.data).get("type") == "rigid" for e in events))
    attached = [json.loads(e.data) for e in events if json.loads(e.data)["kind"] == "rope_attached"]
    assert len(attached) == 1  # the button held over two messages fired once
    (res,) = p.set("rope", rope__type="spring")
    assert res.successful
    p.publish("/joy", release)
    assert p.wait_for(lambda: path and path[-1].poses == [])
    p.publish("/joy", Joy(axes=[0.0, 0.0], buttons=[0, 0, 0]))
    p.spin_for(0.1)


@pytest.mark.ros
def test_bad_input_is_ignored_with_a_throttled_warning(sim):
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import Joy

    _reset(sim)
    p = sim.probe
    bad = Twist()
    bad.linear.x = float("nan")
    huge = Twist()
    huge.linear.x = 1e6
    for _ in range(20):
        p.publish("/cmd_vel", bad)
        p.publish("/cmd_vel", huge)
        p.publish("/joy", Joy(axes=[0.0], buttons=[]))
        p.spin_for(0.02)
    assert p.wait_for(lambda: "ignored /cmd_vel" in sim.log() and "ignored /joy" in sim.log())
    log = sim.log()
    assert 1 <= log.count("ignored /cmd_vel") < 10  # throttled, not one line per message
    assert "joy: 1 axes" in log
    x, _ = _odom_xy(sim)
    assert x == pytest.approx(SPAWN[0], abs=0.05)  # nothing moved the avatar


@pytest.mark.ros
def test_pause_step_resume(sim):
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import SetBool

    p = sim.probe
    res = p.trigger("/world/step")
    assert not res.success and "not paused" in res.message
    try:
        res = p.call(SetBool, "/world/pause", SetBool.Request(data=True))
        assert res.success and "paused" in res.message
        clock = p.listen("/clock", Clock)
        p.spin_for(0.3)  # let a message already in flight arrive
        clock.clear()
        p.spin_for(0.6)
        assert clock == []  # paused: no steps, no /clock
        res = p.trigger("/world/step")
        assert res.success, res.message
        assert p.wait_for(lambda: len(clock) >= 1)
        t1 = _clock_t(clock[-1])
        res = p.trigger("/world/step")
        assert p.wait_for(lambda: len(clock) >= 2)
        assert _clock_t(clock[-1]) - t1 == pytest.approx(DT, abs=1e-6)
    finally:
        res = p.call(SetBool, "/world/pause", SetBool.Request(data=False))
        assert res.success
    n = len(clock)
    assert p.wait_for(lambda: len(clock) > n + 10)


@pytest.mark.ros
def test_markers_and_diagnostics(sim):
    from diagnostic_msgs.msg import DiagnosticArray
    from visualization_msgs.msg import MarkerArray

    from rope_sim.adapters.ros.world_node import LATCHED_QOS

    p = sim.probe
    markers = p.listen("/markers", MarkerArray, LATCHED_QOS)
    diags = p.listen("/diagnostics", DiagnosticArray)

    def namespaces():
        return {m.ns for a in markers for m in a.markers}

    assert p.wait_for(lambda: {"level", "avatar", "facing", "rope", "aim"} <= namespaces())
    level = next(m for a in markers for m in a.markers if m.ns == "level")
    assert level.type == level.CUBE_LIST and len(level.points) == int(load_level(find_level("default")).solid.sum())
    assert p.wait_for(lambda: len(diags) > 0, 5.0)
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    for key in ("step_time_mean_ms", "step_time_max_ms", "rtf", "bodies", "rope", "paused"):
        assert key in values
    assert int(values["bodies"]) >= 1 and values["paused"] in ("true", "false")


@pytest.mark.ros
def test_level_parameter_reloads_the_level(sim):
    from std_msgs.msg import String

    p = sim.probe
    events = p.listen("/events", String)
    (res,) = p.set("world", level=str(find_level("default")))  # a path works too
    assert res.successful, res.reason
    assert p.wait_for(lambda: any(json.loads(e.data)["kind"] == "level_loaded" for e in events))
    (res,) = p.set("world", level="default.tmx")
    assert res.successful


@pytest.mark.ros
def test_joy_driver_stick_left_walks_left_over_dds(sim):
    """axis 0 = +1 is the joy driver's "left": the avatar must walk left (it walked right)."""
    from sensor_msgs.msg import Joy

    _reset(sim)
    p = sim.probe
    x0, _ = _odom_xy(sim)
    axes, buttons = driver_joy(a0=1.0)
    left = Joy(axes=axes, buttons=buttons)
    end = p.wait_for(lambda: (p.publish("/joy", left), _odom_xy(sim)[0] < x0 - 1.0)[1])
    rest_axes, _ = driver_joy()
    p.publish("/joy", Joy(axes=rest_axes, buttons=buttons))
    assert end, f"avatar at x = {_odom_xy(sim)[0]:.2f} m after stick left from {x0:.2f} m"


@pytest.mark.ros
def test_teleop_twist_keyboard_keys_walk_and_jump_over_dds(sim):
    """The Twists teleop_twist_keyboard sends for l, j and t (angular.z -1, +1; linear.z +0.5)."""
    p = sim.probe
    for key, moved in (("l", lambda x, y, x0, y0: x > x0 + 1.0), ("j", lambda x, y, x0, y0: x < x0 - 1.0),
                       ("t", lambda x, y, x0, y0: y > y0 + 0.5)):
        _reset(sim)
        x0, y0 = _odom_xy(sim)
        x, y, z, az = TELEOP_TWIST_KEYBOARD[key]
        p.hold(x, y, z, az)
        ok = p.wait_for(lambda: moved(*_odom_xy(sim), x0, y0))
        p.hold(*TELEOP_TWIST_KEYBOARD["k"])
        assert ok, f"key {key}: avatar at {_odom_xy(sim)} from ({x0:.2f}, {y0:.2f})"


@pytest.mark.ros
def test_unpaced_sim_runs_ahead_of_the_wall_clock_publishing_every_step(ros_domain_id, tmp_path):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    log_path = tmp_path / "sim.log"
    proc = start_sim(ros_domain_id, log_path, "-p", "sim.unpaced:=true", "-p", "physics.rate:=60")
    probe = Probe(ros_domain_id)
    try:
        wait_running(probe, proc, log_path)
        deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        clock = probe.listen("/clock", Clock, deep, key="deep_clock")
        w0 = time.monotonic()
        probe.spin_for(1.5)
        wall = time.monotonic() - w0
        stamps = [m.clock.sec * 10**9 + m.clock.nanosec for m in clock]
        assert len(stamps) > 100, log_path.read_text(errors="replace")
        sim_s = (stamps[-1] - stamps[0]) * 1e-9
        print(f"\nunpaced: {sim_s:.1f} s of sim time in {wall:.1f} s of wall, {len(stamps)} steps received")
        assert sim_s > 2.0 * wall, (sim_s, wall)  # faster than real time
        steps = np.diff(np.array(stamps)) * 1e-9 * 60.0
        assert np.all(np.abs(steps - np.round(steps)) < 1e-6) and np.all(steps >= 1.0 - 1e-6)  # on the grid
        # One /clock per step, not one per slice of steps: most arrive one step apart. (A reader
        # on a loaded machine can miss some: DDS drops what its buffers cannot hold, and the sim
        # never waits for a reader. That every step is handed to DDS is tested in-process below.)
        assert np.median(steps) == pytest.approx(1.0), np.unique(np.round(steps), return_counts=True)
        # Input and services are still served between slices. The reliable readers go first: a
        # Python reader that cannot keep up with thousands of steps a second gets its own service
        # responses late or not at all (docs/ros.md, "Unpaced").
        probe.unlisten("deep_clock")
        probe.unlisten("/clock")
        assert probe.trigger("/world/reset").success
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        odom = probe.listen("/avatar/odom", Odometry, latest, key="latest_odom")
        right = Twist()
        right.linear.x = 1.0
        assert probe.wait_for(lambda: (probe.publish("/cmd_vel", right),
                                       bool(odom) and odom[-1].pose.pose.position.x > SPAWN[0] + 1.0)[1])
        probe.unlisten("latest_odom")
        (res,) = probe.set("world", sim__unpaced=False)
        assert res.successful
        (res,) = probe.set("world", sim__unpaced=3)
        assert not res.successful
    finally:
        probe.close()
    assert stop(proc) in (0, -signal.SIGINT)
    assert "Traceback" not in log_path.read_text(errors="replace")


@pytest.mark.ros
def test_per_step_topics_are_built_only_while_someone_subscribes(ros_domain_id):
    """/markers, /rope/path, /avatar/odom and /clock are sent only with a subscriber. The
    nodes learn of subscribers from matched events, so the probe's executor spins them too (as the
    sim's does); the counts are taken around the steps only, not the waits (their timers run then)."""
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray

    from rope_sim.adapters.ros.rope_node import RopeNode
    from rope_sim.adapters.ros.world_node import LATCHED_QOS, WorldNode

    probe = Probe(ros_domain_id)
    try:
        world_node, rope_node = WorldNode(context=probe.ctx), RopeNode(context=probe.ctx)
        session = SimSession(load_level(find_level("default")), {})
        world_node.attach(session)
        rope_node.attach(session)
        probe.executor.add_node(world_node)
        probe.executor.add_node(rope_node)
        sent = {"markers": 0, "path": 0, "odom": 0, "clock": 0}
        for node, attr, key in ((world_node, "pub_markers", "markers"), (rope_node, "pub_path", "path"),
                                (world_node, "pub_odom", "odom")):
            pub = getattr(node, attr)
            real = pub.publish
            pub.publish = lambda msg, real=real, key=key: (sent.__setitem__(key, sent[key] + 1), real(msg))
        real_clock = world_node._send_clock  # /clock goes out as bytes, past Publisher.publish
        world_node._send_clock = lambda raw: (sent.__setitem__("clock", sent["clock"] + 1), real_clock(raw))
        session.set_paused(True)
        for _ in range(20):
            assert session.step_once().ok
        assert sent == {"markers": 0, "path": 0, "odom": 0, "clock": 0}
        probe.listen("/markers", MarkerArray, LATCHED_QOS)
        probe.listen("/rope/path", PathMsg)
        probe.listen("/avatar/odom", Odometry)
        probe.listen("/clock", Clock)
        assert probe.wait_for(lambda: world_node._readers.count["markers"] > 0
                              and rope_node._readers.count["path"] > 0
                              and world_node._readers.count["odom"] > 0
                              and world_node._readers.count["clock"] > 0)
        assert world_node.pub_odom.get_subscription_count() > 0
        before = dict(sent)
        for _ in range(5):
            session.step_once()
        assert {k: sent[k] - before[k] for k in sent} == {"markers": 5, "path": 5, "odom": 5, "clock": 5}
        session.set_params({"sim.unpaced": True})
        session.set_paused(False)
        before, n = dict(sent), session.tick()  # one unpaced slice: many steps, each one published
        assert n > 1 and {k: sent[k] - before[k] for k in sent} == {"markers": n, "path": n, "odom": n, "clock": n}
        for key in ("/markers", "/rope/path", "/avatar/odom", "/clock"):  # the readers leave: sending stops
            probe.node.destroy_subscription(probe._subs.pop(key))
        assert probe.wait_for(lambda: not world_node._readers.any and not rope_node._readers.any)
        session.set_paused(True)
        before = dict(sent)
        for _ in range(3):
            session.step_once()
        assert {k: sent[k] - before[k] for k in sent} == {"markers": 0, "path": 0, "odom": 0, "clock": 0}
        probe.executor.remove_node(world_node)
        probe.executor.remove_node(rope_node)
        world_node.destroy_node()
        rope_node.destroy_node()
    finally:
        probe.close()


@pytest.mark.ros
@pytest.mark.parametrize("kind", ["events", "single"])
def test_ros_process_spins_in_the_background_and_shuts_down_in_order(ros_domain_id, kind):
    """spin.RosProcess: a background spin thread is joined before rclpy.shutdown, the nodes are
    destroyed, and the signal handlers and mask are as before."""
    import threading

    import rclpy

    from rope_sim.adapters.ros import spin

    before_handler = signal.getsignal(signal.SIGINT)
    before_mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    ticks = []
    with spin.RosProcess(["test"]) as ros:
        assert signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # held until spinning
        node = rclpy.create_node(f"spin_test_{kind}")
        node.create_timer(0.01, lambda: ticks.append(threading.current_thread().name))
        ros.start(node, executor=spin.make_executor(kind))
        assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])
        end = time.monotonic() + WAIT
        while len(ticks) < 5 and time.monotonic() < end:
            time.sleep(0.01)
        assert not ros.stopping
        ros.request_stop()
        thread = ros._thread
    assert ros.stopping and not thread.is_alive() and not rclpy.ok()
    assert len(ticks) >= 5 and set(ticks) == {"ros_spin"}  # callbacks ran on the spin thread
    assert signal.getsignal(signal.SIGINT) is before_handler
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == before_mask
    with pytest.raises(ValueError, match="unknown executor"):
        spin.make_executor("fast")


# --- process lifecycle ----------------------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_cleanly_and_unwritable_record_path_is_reported(sig, ros_domain_id, tmp_path):
    log_path = tmp_path / "sim.log"
    proc = start_sim(ros_domain_id, log_path, "-p", f"record.path:={tmp_path}/missing/dir/x.rrd")
    probe = Probe(ros_domain_id)
    try:
        wait_running(probe, proc, log_path)
    finally:
        probe.close()
    code = stop(proc, sig)
    log = log_path.read_text(errors="replace")
    assert code in (0, -sig), log
    assert "Traceback" not in log, log
    assert "not recording to a file" in log and "does not exist" in log


@pytest.mark.ros
def test_invalid_start_parameter_exits_with_a_message(ros_domain_id, tmp_path):
    log_path = tmp_path / "sim.log"
    proc = start_sim(ros_domain_id, log_path, "-p", "gravity:=500.0")
    assert proc.wait(timeout=30) == 2
    log = log_path.read_text(errors="replace")
    assert "gravity" in log and "maximum" in log and "Traceback" not in log


@pytest.mark.ros
def test_record_path_writes_a_recording_with_the_fire(ros_domain_id, tmp_path):
    pytest.importorskip("rerun")
    replay = pytest.importorskip("rope_sim.replay")
    rrd = tmp_path / "session.rrd"
    log_path = tmp_path / "sim.log"
    proc = start_sim(ros_domain_id, log_path, "-p", f"record.path:={rrd}")
    probe = Probe(ros_domain_id)
    try:
        wait_running(probe, proc, log_path)
        probe.hold(y=1.0)
        probe.spin_for(0.3)
        res = probe.trigger("/rope/fire")
        probe.hold()
        assert res.success, res.message
        probe.spin_for(0.5)
    finally:
        probe.close()
    assert stop(proc) in (0, -signal.SIGINT)
    log = log_path.read_text(errors="replace")
    assert "Traceback" not in log and f"recording to {rrd}" in log, log
    rec = replay.read_recording(str(rrd))
    assert len(rec.steps) > 30
    actions = [a for step in rec.steps for a in rec.inputs[step].get("actions", [])]
    assert any(a[0] == "fire" for a in actions), actions
