"""The test side of the DDS tests: the sim as a subprocess (:class:`RunningSim`), and one rclpy
probe node (:class:`Probe`).

Shared by tests/ros/test_ros_sim.py, tests/ros/test_load_faults.py and tests/fuzz/test_fuzz.py. Every process
runs on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on its own ROS_DOMAIN_ID. The probe is
spun only inside its waits, on a SingleThreadedExecutor.
"""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PKG_DIR = REPO / "src" / "rope_sim"

WAIT = 20.0  # s: bounds every wait (only how long a failure takes; nothing asserts on it)


def next_domain() -> int:
    """A ROS_DOMAIN_ID from conftest's per-run sequence (module-scoped fixtures need their own)."""
    gen = getattr(sys.modules.get("conftest"), "_domains", None)
    if gen is not None:
        return next(gen)
    return 1 + (os.getpid() * 7 + int(time.time())) % 101


def sim_env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys([str(PKG_DIR)] + [
        p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]))
    return env


_PROBE_IDS = itertools.count()
STARTED: list[subprocess.Popen] = []  # every sim start_sim made (conftest ends those a test leaves running)


def start_sim(domain: int, log_path: Path, *ros_args: str) -> subprocess.Popen:
    """``python -m rope_sim.sim --ros-args ...`` with stdout and stderr into ``log_path``."""
    cmd = [sys.executable, "-m", "rope_sim.sim"] + (["--ros-args", *ros_args] if ros_args else [])
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, env=sim_env(domain), stdout=log, stderr=subprocess.STDOUT, cwd=str(REPO))
    STARTED.append(proc)
    return proc


def end_left_running(since: int) -> list[int]:
    """Kill the sims started since ``STARTED[since]`` that still run (a test that failed before its
    ``stop``) and return their pids: left running, one burns a core and answers a later test that
    draws the same domain id."""
    left = [p for p in STARTED[since:] if p.poll() is None]
    for proc in left:
        proc.kill()
        proc.wait()
    del STARTED[since:]
    return [p.pid for p in left]


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 15.0):
    """Signal the process and wait; returns its exit status (None if it had to be killed)."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return None
    return proc.returncode


def read(path: Path) -> str:
    return Path(path).read_text(errors="replace")


def clock_s(msg) -> float:
    return msg.clock.sec + msg.clock.nanosec * 1e-9


class Probe:
    """A test-side rclpy node on its own context and domain, spun only inside its waits: topics,
    a repeating /cmd_vel, services, parameters (as ``ros2 param`` sets them, and raw requests
    with any ParameterValue) and /diagnostics."""

    spin_step = 0.02  # s: longest single spin inside a wait

    def __init__(self, domain: int, name: str = "test_probe"):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        # (a name of its own: two probes of one process under one name share rosout's publisher)
        self.node = rclpy.create_node(f"{name}_{os.getpid()}_{next(_PROBE_IDS)}", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.msgs = defaultdict(list)
        self._subs, self._pubs, self._clients, self._param_clients = {}, {}, {}, {}
        self._cmd = self._cmd_pub = None
        self._holding = False

    # topics
    def listen(self, topic: str, msg_type, qos=10, key=None) -> list:
        key = key or topic
        store = self.msgs[key]
        store.clear()  # the subscription keeps appending to this same list
        if key not in self._subs:
            self._subs[key] = self.node.create_subscription(msg_type, topic, store.append, qos)
        return store

    def unlisten(self, key: str) -> None:
        """Drop the subscription ``listen`` made under ``key`` (its list keeps what it got)."""
        sub = self._subs.pop(key, None)
        if sub is not None:
            self.node.destroy_subscription(sub)

    def publisher(self, topic: str, msg_type, qos=10):
        if topic not in self._pubs:
            self._pubs[topic] = self.node.create_publisher(msg_type, topic, qos)
        return self._pubs[topic]

    def publish(self, topic: str, msg) -> None:
        self.publisher(topic, type(msg)).publish(msg)

    # spinning
    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(self.spin_step, max(0.0, end - time.monotonic())))

    def wait_for(self, cond, timeout: float = WAIT) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=self.spin_step)
        return bool(cond())

    def complete(self, future, timeout: float = WAIT, what: str = "the request"):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f"no answer to {what} in time"
        return future.result()

    # services
    def client(self, srv_type, name: str, timeout: float = WAIT):
        c = self._clients.get(name)
        if c is None:
            c = self._clients[name] = self.node.create_client(srv_type, name)
        assert self.wait_for(c.service_is_ready, timeout), f"service {name} not available"
        return c

    def call(self, srv_type, name: str, request=None, timeout: float = WAIT):
        future = self.client(srv_type, name, timeout).call_async(request or srv_type.Request())
        return self.complete(future, timeout, name)

    def trigger(self, name: str):
        from std_srvs.srv import Trigger

        return self.call(Trigger, name)

    # /cmd_vel held like a teleop does
    def hold(self, x=0.0, y=0.0, z=0.0, az=0.0) -> None:
        """Publish this /cmd_vel (linear x, y, z, angular z) at 20 Hz while spinning (a zero one
        stops the repeats)."""
        from geometry_msgs.msg import Twist

        if self._cmd_pub is None:
            self._cmd = Twist()
            self._cmd_pub = self.node.create_publisher(Twist, "/cmd_vel", 10)
            self.node.create_timer(0.05, self._send_cmd)
        self._cmd.linear.x, self._cmd.linear.y, self._cmd.linear.z = float(x), float(y), float(z)
        self._cmd.angular.z = float(az)
        self._holding = (x, y, z, az) != (0.0, 0.0, 0.0, 0.0)
        self._cmd_pub.publish(self._cmd)

    def _send_cmd(self) -> None:
        if self._holding:
            self._cmd_pub.publish(self._cmd)

    # parameters (the services `ros2 param` uses)
    def params(self, node_name: str):
        from rclpy.parameter_client import AsyncParameterClient

        client = self._param_clients.get(node_name)
        if client is None:
            client = self._param_clients[node_name] = AsyncParameterClient(self.node, node_name)
            assert self.wait_for(client.services_are_ready), f"parameter services of {node_name}"
        return client

    def get(self, node_name: str, *names: str) -> list:
        from rclpy.parameter import parameter_value_to_python

        res = self.complete(self.params(node_name).get_parameters(list(names)))
        return [parameter_value_to_python(v) for v in res.values]

    def set(self, node_name: str, **values):
        """``set("rope", rope__type="rigid")``: ``__`` stands for the dot of the name."""
        from rclpy.parameter import Parameter

        params = [Parameter(k.replace("__", "."), value=v) for k, v in values.items()]
        return self.complete(self.params(node_name).set_parameters(params)).results

    def set_raw(self, node: str, param_msgs: list) -> list:
        """A SetParameters request of rcl_interfaces/Parameter messages as given (any type byte)."""
        from rcl_interfaces.srv import SetParameters

        return self.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(parameters=param_msgs)).results

    def diagnostics(self, timeout: float = WAIT) -> dict:
        """The key/values of the next /diagnostics message."""
        from diagnostic_msgs.msg import DiagnosticArray

        diags = self.listen("/diagnostics", DiagnosticArray)
        assert self.wait_for(lambda: len(diags) > 0, timeout), "no /diagnostics"
        return {kv.key: kv.value for kv in diags[-1].status[0].values}

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def wait_running(probe: Probe, proc: subprocess.Popen, log_path: Path, n: int = 3) -> None:
    """Wait until the sim publishes /clock (fails with its log when it exited or stays silent)."""
    from rosgraph_msgs.msg import Clock

    clock = probe.listen("/clock", Clock)
    ok = probe.wait_for(lambda: len(clock) > n or proc.poll() is not None, 30.0)
    assert proc.poll() is None, f"sim exited ({proc.returncode}):\n{read(log_path)}"
    assert ok, f"no /clock from the sim:\n{read(log_path)}"


def clock_advances(probe: Probe, seconds: float = 0.5) -> tuple[float, float]:
    """(sim seconds, wall seconds) of /clock over about ``seconds`` of wall time."""
    from rosgraph_msgs.msg import Clock

    clock = probe.listen("/clock", Clock)
    assert probe.wait_for(lambda: len(clock) > 0)
    t0, w0 = clock_s(clock[-1]), time.monotonic()
    probe.spin_for(seconds)
    assert probe.wait_for(lambda: clock_s(clock[-1]) > t0), "/clock does not advance"
    return clock_s(clock[-1]) - t0, time.monotonic() - w0


class RunningSim:
    """A sim subprocess (``ros_args`` after ``--ros-args``) with a probe on its own domain."""

    def __init__(self, tmp: Path, *ros_args: str, name: str = "sim", domain: int | None = None):
        self.domain = next_domain() if domain is None else domain
        self.log_path = Path(tmp) / f"{name}.log"
        self.proc = start_sim(self.domain, self.log_path, *ros_args)
        self.probe = Probe(self.domain)
        try:
            wait_running(self.probe, self.proc, self.log_path)
        except BaseException:
            self.close()
            raise

    def log(self) -> str:
        return read(self.log_path)

    def close(self, sig=signal.SIGINT):
        self.probe.close()
        return stop(self.proc, sig)
