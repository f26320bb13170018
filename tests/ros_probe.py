"""The test side of the DDS tests: an rclpy node on its own context and domain.

Shared by tests/test_ros_sim.py and tests/test_load_faults.py, which add what each needs
(cmd_vel repeats and the parameter client there; raw parameter services and diagnostics here).
The node is spun only inside its waits, on a SingleThreadedExecutor.
"""
from __future__ import annotations

import os
import time
from collections import defaultdict

WAIT = 20.0  # s: bounds every wait (only how long a failure takes; nothing asserts on it)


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
