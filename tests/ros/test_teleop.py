"""Tests of the keyboard teleop (rope_sim.teleop_keyboard, adapters/keyboard.py, adapters/ros/teleop_node.py)
and rope_sim.adapters.ros_env.

The end-to-end tests run the teleop in a pseudo-terminal, type keys into the
pty master, and check what a fake sim (an rclpy node named ``rope`` in this
process, on the same private ROS domain) receives: /cmd_vel messages, Trigger
calls on /rope/fire and /rope/release, and sets of the rope.type parameter.
Waits are generous and only bound how long a test may take; no assertion is
about wall time. Each test gets its own ROS domain from the ``ros_domain_id`` /
``ros_env`` fixtures of tests/conftest.py.
"""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest

from rope_sim.adapters.ros_env import ensure_loopback_env
from rope_sim.adapters.keyboard import (DOWN, FIRE, JUMP, LEFT, QUIT, RIGHT, TYPE_RIGID, UP, HoldState,
                                        KeyDecoder)

PKG_DIR = Path(__file__).resolve().parents[2] / "src" / "rope_sim"

ARROW_UP, ARROW_DOWN, ARROW_RIGHT, ARROW_LEFT = b"\x1b[A", b"\x1b[B", b"\x1b[C", b"\x1b[D"
KEY_TIMEOUT = 0.6

# ---------------------------------------------------------------------------
# Pure-Python pieces: no ROS, no terminal
# ---------------------------------------------------------------------------

def test_ensure_loopback_env_puts_dds_on_loopback_unless_network_is_chosen(monkeypatch):
    # Changed on purpose by issue 15 item 6: a SUBNET range no longer opts out (ROPE_SIM_DDS=network
    # does); loopback mode keeps LOCALHOST and adds the packaged Fast DDS profile. Full cases in
    # tests/ros/test_dds_loopback.py.
    monkeypatch.setattr(os, "environ", dict(os.environ))  # this process's own stays as it is
    monkeypatch.delenv("ROPE_SIM_DDS", raising=False)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    assert ensure_loopback_env().mode == "loopback"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fastdds_loopback.xml")
    monkeypatch.setenv("ROPE_SIM_DDS", "network")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    assert ensure_loopback_env().mode == "network"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_decoder_arrows_wasd_and_split_sequences():
    d = KeyDecoder()
    assert d.feed(b"\x1b[A\x1b[B\x1b[C\x1b[D", 0.0) == [UP, DOWN, RIGHT, LEFT]
    assert d.feed(b"\x1bOA\x1bOC", 0.0) == [UP, RIGHT]  # application cursor mode
    assert d.feed(b"\x1b[1;2D", 0.0) == [LEFT]  # Shift+Left
    assert d.feed(b"wAsDzX2q", 0.0) == [UP, LEFT, DOWN, RIGHT, JUMP, FIRE, TYPE_RIGID, QUIT]
    assert d.feed(b"\x03", 0.0) == [QUIT]
    # A sequence split over reads is completed by the next read.
    assert d.feed(b"\x1b", 1.0) == []
    assert d.feed(b"[", 1.01) == []
    assert d.feed(b"C", 1.02) == [RIGHT]
    assert not d.pending
    # Unknown sequences (F5 = ESC [ 1 5 ~) and keys are ignored.
    assert d.feed(b"\x1b[15~k", 2.0) == []


def test_decoder_lone_escape_is_dropped_after_a_while():
    d = KeyDecoder()
    assert d.feed(b"\x1b", 0.0) == []
    assert d.flush_stale(0.01) == []  # may still become a sequence
    assert d.pending
    assert d.flush_stale(1.0) == []
    assert not d.pending
    assert d.feed(b"\x1bd", 2.0) == [RIGHT]  # ESC + letter (Alt+d): the ESC is dropped


def test_hold_state_timeout_opposites_chords_and_debounce():
    h = HoldState(timeout=0.6)
    assert h.axes(0.0) == (0.0, 0.0, 0.0)
    assert h.press(RIGHT, 0.0) is True
    assert h.press(RIGHT, 0.05) is False  # an auto-repeat, not a new press
    assert h.axes(0.5) == (1.0, 0.0, 0.0)
    assert h.axes(0.7) == (0.0, 0.0, 0.0)  # no repeat for longer than the timeout: released
    # Opposite arrows: the latest wins.
    h.press(RIGHT, 1.0)
    h.press(LEFT, 1.1)
    assert h.axes(1.2) == (-1.0, 0.0, 0.0)
    # Chord: the terminal only repeats the newest key (Up); Right stays held while Up repeats.
    h = HoldState(timeout=0.6)
    h.press(RIGHT, 0.0)
    for i in range(1, 30):
        h.press(UP, 0.1 * i)
    assert h.axes(3.0) == (1.0, 1.0, 0.0)
    assert h.axes(3.6) == (0.0, 0.0, 0.0)
    # Jump is kept alive only by its own presses: a tapped Z does not stick to a repeating arrow.
    h = HoldState(timeout=0.6)
    h.press(JUMP, 0.0)
    for i in range(1, 30):
        h.press(RIGHT, 0.1 * i)
    assert h.axes(2.9) == (1.0, 0.0, 0.0)
    # Actions: an edge on the first press only, auto-repeats swallowed, a new press after the timeout.
    h = HoldState(timeout=0.6)
    assert h.press(FIRE, 0.0) is True
    assert h.press(FIRE, 0.5) is False
    assert h.press(FIRE, 0.55) is False
    assert h.press(FIRE, 2.0) is True
    assert h.seconds_to_next_expiry(2.0) == pytest.approx(0.6)


# ---------------------------------------------------------------------------
# End to end: the teleop in a pty, a fake sim in this process
# ---------------------------------------------------------------------------

class FakeSim:
    """Node ``rope`` with a rope.type parameter, /rope/fire and /rope/release, and a /cmd_vel recorder."""

    FIRE_ANSWER = "fired: attached at (3.25, 7.50) length 4.2 m"
    RELEASE_ANSWER = "released: rope detached"

    def __init__(self, domain: int):
        import rclpy
        from geometry_msgs.msg import Twist
        from rcl_interfaces.msg import SetParametersResult
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        ensure_loopback_env()
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("rope", context=self.context)
        self.node.declare_parameter("rope.type", "spring")
        self.lock = threading.Lock()
        self.cmd = []  # (x, y, z)
        self.fire_calls = 0
        self.release_calls = 0

        def on_set(params):
            for p in params:
                if p.name == "rope.type" and p.value == "straight":
                    return SetParametersResult(successful=False, reason="fake sim refuses straight ropes")
            return SetParametersResult(successful=True)

        def on_cmd(msg):
            with self.lock:
                self.cmd.append((msg.linear.x, msg.linear.y, msg.linear.z))

        def on_fire(_req, resp):
            with self.lock:
                self.fire_calls += 1
            resp.success, resp.message = True, self.FIRE_ANSWER
            return resp

        def on_release(_req, resp):
            with self.lock:
                self.release_calls += 1
            resp.success, resp.message = True, self.RELEASE_ANSWER
            return resp

        self.node.add_on_set_parameters_callback(on_set)
        self.node.create_subscription(Twist, "/cmd_vel", on_cmd, 50)
        self.node.create_service(Trigger, "/rope/fire", on_fire)
        self.node.create_service(Trigger, "/rope/release", on_release)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def messages(self):
        with self.lock:
            return list(self.cmd)

    def rope_type(self) -> str:
        return self.node.get_parameter("rope.type").value

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()


class PtyTeleop:
    """The teleop as a subprocess whose stdin/stdout/stderr is the slave side of a fresh pty."""

    def __init__(self, env, extra_ros_args=()):
        self.master, self.slave = os.openpty()
        self.attrs_before = termios.tcgetattr(self.slave)
        cmd = [sys.executable, "-m", "rope_sim.teleop_keyboard", "--ros-args",
               "-p", f"key_timeout:={KEY_TIMEOUT}", *extra_ros_args]
        self.proc = subprocess.Popen(cmd, stdin=self.slave, stdout=self.slave, stderr=self.slave, env=env,
                                     start_new_session=True, close_fds=True)
        self._out = bytearray()
        self._lock = threading.Lock()
        self._stop = False
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        while not self._stop:
            r, _, _ = select.select([self.master], [], [], 0.05)
            if r:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    return
                with self._lock:
                    self._out += data

    @property
    def output(self) -> str:
        with self._lock:
            return self._out.decode(errors="replace")

    def send(self, data: bytes):
        os.write(self.master, data)

    def wait_output(self, text: str, timeout: float = 15.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output:
                return True
            if self.proc.poll() is not None:
                time.sleep(0.1)
                return text in self.output
            time.sleep(0.02)
        return False

    def wait_ready(self):
        assert self.wait_output("teleop_keyboard ready"), f"teleop did not start:\n{self.output}"

    def wait_exit(self, timeout: float = 15.0) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            # Still running: SIGABRT makes its faulthandler print where every thread is (RosProcess
            # enables it), which the failure then shows.
            self.proc.send_signal(signal.SIGABRT)
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
            time.sleep(0.2)  # (the reader drains the pty)
            raise AssertionError(f"teleop did not exit within {timeout:g} s; its output, with the stacks "
                                 f"SIGABRT dumped:\n{self.output}") from None

    def attrs_now(self):
        return termios.tcgetattr(self.slave)

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5)
        self._stop = True
        self._reader.join(timeout=2)
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def sim(ros_domain_id):
    fake = FakeSim(ros_domain_id)
    yield fake
    fake.close()


@pytest.fixture
def teleop(ros_env):
    procs = []

    def start(*extra):
        p = PtyTeleop(ros_env, extra)
        procs.append(p)
        p.wait_ready()
        return p

    yield start
    for p in procs:
        p.close()


def hold_until(t: PtyTeleop, sim: FakeSim, keys, pred, timeout=15.0, period=0.05):
    """Type ``keys`` repeatedly (like auto-repeat) until a /cmd_vel message satisfies ``pred``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for k in keys:
            t.send(k)
        if any(pred(m) for m in sim.messages()):
            return True
        time.sleep(period)
    return False


def press_until(t: PtyTeleop, key: bytes, cond, timeout=15.0):
    """Press an action key (waiting out its debounce between tries) until ``cond()`` holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        t.send(key)
        inner = time.monotonic() + KEY_TIMEOUT + 0.3
        while time.monotonic() < inner:
            if cond():
                return True
            time.sleep(0.02)
    return False


def wait_for(cond, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_not_a_tty_exits_2_without_ros(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(PKG_DIR),
               # If rclpy.init were called, this would make it fail with a different error and code.
               ROS_DOMAIN_ID="not-a-number")
    res = subprocess.run([sys.executable, "-m", "rope_sim.teleop_keyboard"], stdin=subprocess.DEVNULL,
                         capture_output=True, text=True, env=env, timeout=30)
    assert res.returncode == 2
    assert "teleop_keyboard needs an interactive terminal" in res.stderr
    assert "RCLError" not in res.stderr


@pytest.mark.ros
def test_arrows_diagonal_opposite_and_release(sim, teleop):
    t = teleop()
    assert termios.tcgetattr(t.slave)[3] & termios.ICANON == 0, "teleop did not put the terminal in raw mode"
    assert hold_until(t, sim, [ARROW_RIGHT], lambda m: m == (1.0, 0.0, 0.0)), sim.messages()
    # Right held, then Up pressed: the terminal now repeats only Up; the diagonal holds.
    assert hold_until(t, sim, [ARROW_UP], lambda m: m == (1.0, 1.0, 0.0)), sim.messages()
    # ... and keeps holding while only Up repeats, well past key_timeout after the last Right.
    end = time.monotonic() + KEY_TIMEOUT + 0.6
    while time.monotonic() < end:
        t.send(ARROW_UP)
        time.sleep(0.04)
    assert sim.messages()[-1] == (1.0, 1.0, 0.0), sim.messages()[-5:]
    # Opposite press: the latest wins (Left replaces Right, Up is still held).
    assert hold_until(t, sim, [ARROW_LEFT], lambda m: m[0] == -1.0), sim.messages()
    # Let go of everything: a zero Twist follows within about key_timeout.
    n = len(sim.messages())
    assert wait_for(lambda: (0.0, 0.0, 0.0) in sim.messages()[n:], timeout=KEY_TIMEOUT + 5.0), sim.messages()[n:]
    # ... and nothing but zeros after it (the teleop goes quiet once released).
    time.sleep(KEY_TIMEOUT)
    tail = sim.messages()[n:]
    first_zero = tail.index((0.0, 0.0, 0.0))
    assert all(m == (0.0, 0.0, 0.0) for m in tail[first_zero:]), tail
    # WASD works too: d + w = diagonal.
    assert hold_until(t, sim, [b"d", b"w"], lambda m: m == (1.0, 1.0, 0.0)), sim.messages()
    assert hold_until(t, sim, [b"s"], lambda m: m == (1.0, -1.0, 0.0)), sim.messages()


@pytest.mark.ros
def test_steady_rate_while_held(sim, teleop):
    t = teleop("-p", "rate:=20.0")
    assert hold_until(t, sim, [ARROW_DOWN], lambda m: m == (0.0, -1.0, 0.0))
    n = len(sim.messages())
    # Keep the key "held" with one press per 0.3 s (< key_timeout): the node keeps publishing on its own.
    for _ in range(5):
        t.send(ARROW_DOWN)
        time.sleep(0.3)
    held = [m for m in sim.messages()[n:] if m == (0.0, -1.0, 0.0)]
    assert len(held) >= 10, f"expected a steady stream, got {len(held)} messages"


@pytest.mark.ros
def test_jump(sim, teleop):
    t = teleop()
    assert hold_until(t, sim, [b"z"], lambda m: m[2] == 1.0), sim.messages()
    n = len(sim.messages())
    assert wait_for(lambda: (0.0, 0.0, 0.0) in sim.messages()[n:], timeout=KEY_TIMEOUT + 5.0)


@pytest.mark.ros
def test_fire_and_release_call_services(sim, teleop):
    t = teleop()
    assert press_until(t, b"x", lambda: sim.fire_calls > 0), t.output
    assert t.wait_output(FakeSim.FIRE_ANSWER, timeout=5.0), t.output
    assert press_until(t, b"c", lambda: sim.release_calls > 0), t.output
    assert t.wait_output(FakeSim.RELEASE_ANSWER, timeout=5.0), t.output
    # A held X (auto-repeat) fires once, not once per repeat.
    time.sleep(KEY_TIMEOUT + 0.2)
    before = sim.fire_calls
    for _ in range(10):
        t.send(b"x")
        time.sleep(0.03)
    assert wait_for(lambda: sim.fire_calls == before + 1, timeout=5.0)
    time.sleep(0.3)
    assert sim.fire_calls == before + 1


@pytest.mark.ros
def test_rope_type_keys_set_parameter(sim, teleop):
    t = teleop()
    assert sim.rope_type() == "spring"
    assert press_until(t, b"2", lambda: sim.rope_type() == "rigid"), t.output
    assert t.wait_output("rope.type=rigid: set", timeout=5.0), t.output
    # A rejection is printed with its reason.
    t.send(b"3")
    assert t.wait_output("fake sim refuses straight ropes", timeout=10.0), t.output
    assert sim.rope_type() == "rigid"


@pytest.mark.ros
@pytest.mark.parametrize("how", ["q", "ctrl-c"])
def test_quit_key_restores_terminal_and_stops(sim, teleop, how):
    t = teleop()
    assert t.attrs_now() != t.attrs_before, "raw mode not entered"
    assert hold_until(t, sim, [ARROW_RIGHT], lambda m: m == (1.0, 0.0, 0.0))
    t.send(b"q" if how == "q" else b"\x03")
    assert t.wait_exit() == 0, t.output
    assert t.attrs_now() == t.attrs_before
    # The last word on /cmd_vel is an explicit zero.
    assert wait_for(lambda: sim.messages()[-1] == (0.0, 0.0, 0.0), timeout=5.0), sim.messages()[-5:]


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_signals_exit_cleanly_and_restore_terminal(sim, teleop, sig):
    t = teleop()
    assert t.attrs_now() != t.attrs_before, "raw mode not entered"
    t.proc.send_signal(sig)
    assert t.wait_exit() == 0, t.output
    assert t.attrs_now() == t.attrs_before
    assert "Traceback" not in t.output, t.output


@pytest.mark.ros
def test_invalid_parameter_exits_2_with_its_name_and_restores_terminal(ros_env):
    # Changed on purpose (issue 15, parameters from the table): an out-of-range override used to end
    # in a traceback from the node constructor; now it is a one-line error naming the parameter.
    t = PtyTeleop(ros_env, ("-p", "rate:=1000.0"))
    try:
        assert t.wait_exit() == 2, t.output
        assert t.wait_output("parameter 'rate'", timeout=5.0) and "maximum 100" in t.output, t.output
        assert "Traceback" not in t.output, t.output
        assert t.attrs_now() == t.attrs_before
    finally:
        t.close()


@pytest.mark.ros
def test_exception_path_restores_terminal(ros_env):
    # An unexpected failure after raw mode was entered (rclpy.init refuses the domain id).
    t = PtyTeleop(dict(ros_env, ROS_DOMAIN_ID="not-a-number"), ())
    try:
        rc = t.wait_exit()
        assert rc not in (0, 2), t.output
        assert t.wait_output("ROS_DOMAIN_ID", timeout=5.0), t.output
        assert "Traceback" in t.output, t.output
        assert t.attrs_now() == t.attrs_before
    finally:
        t.close()


@pytest.mark.ros
def test_an_integer_rate_is_taken_as_a_float(sim, teleop):
    t = teleop("-p", "rate:=30")
    assert "/cmd_vel at 30 Hz" in t.output, t.output


@pytest.mark.ros
def test_parameters_have_ranges_and_apply_at_run_time(sim, teleop):
    from rcl_interfaces.srv import DescribeParameters
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    t = teleop()
    client = AsyncParameterClient(sim.node, "teleop_keyboard")
    assert client.wait_for_services(timeout_sec=10.0)

    def call(future):
        assert wait_for(future.done, timeout=10.0)
        return future.result()

    desc = call(client.describe_parameters(["rate", "key_timeout"]))
    assert isinstance(desc, DescribeParameters.Response)
    by_name = {d.name: d for d in desc.descriptors}
    assert by_name["rate"].description and by_name["key_timeout"].description
    assert by_name["rate"].floating_point_range[0].to_value == 100.0
    assert by_name["key_timeout"].floating_point_range[0].from_value == 0.05
    res = call(client.set_parameters([Parameter("rate", value=1000.0)]))
    assert not res.results[0].successful
    res = call(client.set_parameters([Parameter("key_timeout", value=0.8)]))
    assert res.results[0].successful
    assert t.wait_output("key_timeout: 0.8 s", timeout=5.0), t.output
    res = call(client.set_parameters([Parameter("rate", value=30.0)]))
    assert res.results[0].successful
    assert t.wait_output("rate: 30 Hz", timeout=5.0), t.output
    got = call(client.get_parameters(["rate", "key_timeout"]))
    assert [v.double_value for v in got.values] == [30.0, 0.8]


@pytest.mark.ros
def test_teleop_and_this_test_process_read_only_loopback(sim, teleop):
    # As the sim (tests/ros/test_dds_loopback.py): every socket read is on 127.0.0.1, and the LOCALHOST
    # transport's send sockets off it never hand anything to the process.
    from test_dds_loopback import check_nothing_foreign_is_read

    t = teleop()
    assert press_until(t, b"x", lambda: sim.fire_calls > 0), t.output  # discovery and data both ran
    for who, pid in (("teleop_keyboard", t.proc.pid), ("the test process", os.getpid())):
        print(who, check_nothing_foreign_is_read(pid))
