"""Speed of the ``sim`` node: its CPU share and achieved real-time factor over a window.

The sim runs as a subprocess on the loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) on a
ROS_DOMAIN_ID of its own, in a generated level: an open room with a slab 10.6 m above the spawn
(12.8 m for the 0.1 m rope). A probe node fires the rope straight up at it (``/rope/fire``, aimed
by ``/cmd_vel``), reels in until the avatar hangs 0.6 m off the floor on about 10 m (12 m) of
rope, and then only listens to
``/diagnostics`` (the heavy topics have no subscriber). The CPU share is the process's user +
system time (psutil) over the window's wall time; the real-time factor is the mean of the
``rtf`` the sim reports in ``/diagnostics`` during the window.

Cases: 60 Hz idle (no rope), 60 Hz hanging on the spring rope (the defaults), and a 0.1 m rope at
240 Hz swinging with recording on (``record.path``), each after a settling wait.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

from . import report as R

GOAL_IDLE, GOAL_HANGING = 0.06, 0.12  # share of one core at 60 Hz
GOAL_SIM_RTF = 0.99  # the 0.1 m rope at 240 Hz with recording on
HOOK_ROW = 36  # the slab's underside at 36 x 0.32 m = 11.52 m, 10.58 m above the avatar's centre
HOOK_ROW_FINE = 43  # 13.76 m: 12.82 m of rope fired, about 12 m (120 points of 0.1 m) once reeled up
LIFT = 0.6  # m the avatar is reeled up off the floor before it hangs
SPAWN_Y = 0.94


def level_xml(hook_row: int = HOOK_ROW) -> str:
    """The room: the default level's frame, walls, floor and ceiling, and one slab over the spawn."""
    from ..tools import make_default_level as L

    features = {k: L.FEATURES[k] for k in ("floor", "ceiling", "left_wall", "right_wall")}
    features["hook"] = (20, hook_row, 30, hook_row + 2)  # x 6.4 .. 9.6 m, above the spawn (x = 8)
    return L.tmx_xml(L.grid(features), L.spawn_xml(), 2)


def _domain() -> int:
    """A ROS_DOMAIN_ID of this run's own: ROPE_SIM_BENCH_ROS_DOMAIN if set (the tests give theirs),
    else one of 1..101 (valid for Fast DDS) other than 0, the machine's default, and the shell's."""
    given = os.environ.get("ROPE_SIM_BENCH_ROS_DOMAIN", "").strip()
    if given:
        return int(given)
    taken = os.environ.get("ROS_DOMAIN_ID", "")
    d = 1 + (os.getpid() * 13 + int(time.time())) % 101
    return d if str(d) != taken else 1 + d % 101


class _Probe:
    """A small rclpy node on its own context: /cmd_vel repeats, Trigger calls, subscriptions."""

    def __init__(self, domain: int):
        # this process joins the graph too: loopback only, whatever the shell says
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ.pop("ROS_STATIC_PEERS", None)
        import rclpy
        from geometry_msgs.msg import Twist
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"speed_probe_{os.getpid()}", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.cmd = Twist()
        self.cmd_pub = self.node.create_publisher(Twist, "/cmd_vel", 10)
        self.node.create_timer(0.05, lambda: self.holding and self.cmd_pub.publish(self.cmd))
        self.holding = False

    def hold(self, x=0.0, y=0.0) -> None:
        self.cmd.linear.x, self.cmd.linear.y = float(x), float(y)
        self.holding = (x, y) != (0.0, 0.0)
        self.cmd_pub.publish(self.cmd)

    def listen(self, topic, msg_type):
        store: list = []
        sub = self.node.create_subscription(msg_type, topic, store.append, 10)
        return store, sub

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def wait_for(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not cond():
            self.ex.spin_once(timeout_sec=0.05)
        return bool(cond())

    def trigger(self, name: str, timeout: float = 20.0):
        from std_srvs.srv import Trigger

        c = self.node.create_client(Trigger, name)
        if not self.wait_for(c.service_is_ready, timeout):
            raise RuntimeError(f"service {name} not available")
        fut = c.call_async(Trigger.Request())
        self.ex.spin_until_future_complete(fut, timeout_sec=timeout)
        if not fut.done():
            raise RuntimeError(f"no answer from {name}")
        self.node.destroy_client(c)
        return fut.result()

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def _start(domain: int, log: Path, params: dict) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    args = [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    with open(log, "wb") as f:
        return subprocess.Popen([sys.executable, "-m", "rope_sim.sim", "--ros-args", *args], env=env, stdout=f,
                                stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen) -> None:
    import signal

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _window(probe: _Probe, proc, seconds: float, diags: list) -> dict:
    import psutil

    ps = psutil.Process(proc.pid)
    diags.clear()
    c0, w0 = ps.cpu_times(), time.monotonic()
    probe.spin_for(seconds)
    c1, w1 = ps.cpu_times(), time.monotonic()
    cpu = (c1.user - c0.user + c1.system - c0.system) / (w1 - w0)
    rtfs, reported = [], []
    for d in diags:
        values = {kv.key: kv.value for kv in d.status[0].values}
        try:
            rtfs.append(float(values["rtf"]))
        except (KeyError, ValueError):
            pass
        for key in ("cpu_share", "cpu", "cpu_percent"):
            if key in values:
                reported.append(values[key])
    return {"cpu_share": cpu, "rtf": sum(rtfs) / len(rtfs) if rtfs else math.nan,
            "rtf_min": min(rtfs) if rtfs else math.nan, "diagnostics": len(diags),
            "reported_cpu": reported[-1] if reported else "", "window_s": w1 - w0}


def _hang(probe: _Probe, odom: list, length: list) -> float:
    """Fire straight up at the slab and reel in until the avatar is LIFT off the floor; rope length."""
    probe.hold(y=1.0)
    probe.spin_for(0.3)
    res = probe.trigger("/rope/fire")
    if not res.success:
        raise RuntimeError(f"fire: {res.message}")
    probe.hold(y=-1.0)
    ok = probe.wait_for(lambda: odom and odom[-1].pose.pose.position.y > SPAWN_Y + LIFT, 20.0)
    probe.hold()
    if not ok:
        raise RuntimeError("the avatar was not reeled off the floor")
    probe.spin_for(0.5)
    return float(length[-1].data) if length else math.nan


def _session(quick: bool, scratch: Path, params: dict, phases) -> list[dict]:
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    domain = _domain()
    log = scratch / f"sim_{domain}_{int(time.time() * 1000)}.log"
    proc = _start(domain, log, params)
    probe = _Probe(domain)
    window, settle = (2.0, 2.0) if quick else (10.0, 4.0)
    rows = []
    try:
        clock, sub = probe.listen("/clock", Clock)
        if not probe.wait_for(lambda: len(clock) > 3 or proc.poll() is not None, 120.0) or proc.poll() is not None:
            raise RuntimeError(f"the sim did not start:\n{log.read_text(errors='replace')[-3000:]}")
        probe.node.destroy_subscription(sub)
        diags, _ = probe.listen("/diagnostics", DiagnosticArray)
        rope_len = math.nan
        for name in phases:
            if name == "idle":
                probe.spin_for(settle)
            elif name in ("hanging", "swinging"):
                if not math.isfinite(rope_len):
                    odom, s1 = probe.listen("/avatar/odom", Odometry)
                    length, s2 = probe.listen("/rope/length", Float64)
                    rope_len = _hang(probe, odom, length)
                    probe.node.destroy_subscription(s1)
                    probe.node.destroy_subscription(s2)
                if name == "swinging":
                    probe.hold(x=1.0)  # a push on the rope (air control pumps a swing)
                    probe.spin_for(0.5)
                    probe.hold()
                probe.spin_for(settle)
            rows.append({"part": "sim", "case": f"{params.get('physics.rate', 60)} Hz {name}", "phase": name,
                         "variant": ", ".join(f"{k} {'on' if k == 'record.path' else v}" for k, v in params.items()
                                              if k != "level") or "defaults",
                         "rope_length": rope_len if name != "idle" else math.nan,
                         **_window(probe, proc, window, diags)})
    finally:
        probe.hold()
        probe.close()
        _stop(proc)
    return rows


def run(quick: bool, scratch: Path) -> list[dict]:
    from ..tools.make_default_level import TILE_IMAGE, render_png

    level, high = scratch / "speed_room.tmx", scratch / "speed_room_high.tmx"
    level.write_text(level_xml(HOOK_ROW))
    high.write_text(level_xml(HOOK_ROW_FINE))
    (scratch / TILE_IMAGE).write_bytes(render_png())
    rows = _session(quick, scratch, {"level": str(level)}, ("idle", "hanging"))
    fine = {"level": str(high), "rope.max_length": 13.0, "physics.rate": 240, "rope.segment_length": 0.1,
            "record.path": str(scratch / "speed_sim.rrd")}
    rows += _session(quick, scratch, fine, ("swinging",))
    return rows


def checks(rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        if r["case"] == "60 Hz idle":
            out.append({"check": "sim at 60 Hz idle: share of a core", "value": r["cpu_share"],
                        "limit": f"<= {GOAL_IDLE:g}", "met": r["cpu_share"] <= GOAL_IDLE, "timing": True})
        elif r["case"] == "60 Hz hanging":
            out.append({"check": f"sim at 60 Hz hanging on a {r['rope_length']:.3g} m spring rope: share of a core",
                        "value": r["cpu_share"], "limit": f"<= {GOAL_HANGING:g}",
                        "met": r["cpu_share"] <= GOAL_HANGING, "timing": True})
        elif r["phase"] == "swinging":
            out.append({"check": f"sim, {r['rope_length']:.3g} m rope of 0.1 m links at 240 Hz swinging, recording: "
                                 "achieved real-time factor", "value": r["rtf"], "limit": f">= {GOAL_SIM_RTF:g}",
                        "met": r["rtf"] >= GOAL_SIM_RTF, "timing": True,
                        "note": f"{100 * r['cpu_share']:.0f} % of a core"})
    return out


def markdown(rows: list[dict]) -> list[str]:
    if not rows:
        return []
    return ["The `sim` node (a subprocess on the loopback; CPU = user + system time over the window's wall time, "
            "psutil; real-time factor = mean of its `/diagnostics` `rtf` in the window):", "",
            R.md_table(rows, ["case", "variant", "rope_length", "cpu_share", "rtf", "rtf_min", "window_s",
                              "reported_cpu"],
                       ["case", "parameters", "rope (m)", "share of a core", "real-time factor", "min",
                        "window (s)", "CPU in /diagnostics"]), ""]
