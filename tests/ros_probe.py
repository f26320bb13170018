"""The test side of the DDS tests: the sim as a subprocess, and an rclpy probe node.

Shared by tests/test_ros_sim.py and tests/test_load_faults.py (and, through the latter,
tests/test_fuzz.py), which add what each needs to ``Probe`` (cmd_vel repeats and the parameter
client there; raw parameter services and diagnostics here). Every process runs on loopback
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on its own ROS_DOMAIN_ID. The probe is spun only
inside its waits, on a SingleThreadedExecutor.
"""
from __future__ import annotations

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


def start_sim(domain: int, log_path: Path, *ros_args: str) -> subprocess.Popen:
    """``python -m rope_sim.sim --ros-args ...`` with stdout and stderr into ``log_path``."""
    cmd = [sys.executable, "-m", "rope_sim.sim"] + (["--ros-args", *ros_args] if ros_args else [])
    with open(log_path, "wb") as log:
        return subprocess.Popen(cmd, env=sim_env(domain), stdout=log, stderr=subprocess.STDOUT, cwd=str(REPO))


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


class Probe:
    """A test-side rclpy node on its own context and domain, spun only inside its waits."""

    spin_step = 0.05  # s: longest single spin inside a wait

    def __init__(self, domain: int, name: str = "test_probe"):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.msgs = defaultdict(list)
        self._subs, self._pubs, self._clients = {}, {}, {}

    # topics
    def listen(self, topic: str, msg_type, qos=10, key=None) -> list:
        key = key or topic
        store = self.msgs[key]
        store.clear()  # the subscription keeps appending to this same list
        if key not in self._subs:
            self._subs[key] = self.node.create_subscription(msg_type, topic, store.append, qos)
        return store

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

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)
