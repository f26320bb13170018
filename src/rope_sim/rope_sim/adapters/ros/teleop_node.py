"""The keyboard teleop node ``/teleop_keyboard``: held keys to /cmd_vel, action keys to services.

- parameters: the rows of the parameter table with ``node == 'teleop_keyboard'`` (``rate``,
  ``key_timeout``), live;
- publishes ``/cmd_vel`` (geometry_msgs/Twist): ``linear.x`` horizontal input in [-1, 1]
  (+1 = right), ``linear.y`` vertical input (+1 = up: aim up; with a rope, up lengthens),
  ``linear.z`` = 1.0 while jump is held. At ``rate`` Hz while a movement key is held, at once on a
  change, once as an explicit zero when everything is released, and once more on exit;
- calls ``/rope/fire``, ``/rope/release`` (std_srvs/Trigger) and ``/rope/set_parameters``
  (``rope.type``) asynchronously; each answer is printed when it arrives, or a timeout.

The key handling (which keys are held) is :class:`rope_sim.adapters.keyboard.HoldState`; the main
thread calls :meth:`press`/:meth:`refresh` and the actions, the executor thread runs the timer and
the service answers, so the shared state sits behind one lock.
"""
from __future__ import annotations

import threading
import time
from typing import List, Optional, Tuple

from geometry_msgs.msg import Twist
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.node import Node
from std_srvs.srv import Trigger

from rope_sim.adapters.keyboard import ZERO, Console, HoldState

from .params_bridge import ParamGuard, declare_from_table

__all__ = ["SERVICE_TIMEOUT_S", "TeleopKeyboardNode"]

SERVICE_TIMEOUT_S = 3.0  # a service call without an answer by then is given up and reported


class TeleopKeyboardNode(Node):
    def __init__(self, console: Console, **kwargs) -> None:
        super().__init__("teleop_keyboard", **kwargs)
        values = declare_from_table(self, "teleop_keyboard")  # ParamError on a bad override
        guard = ParamGuard("teleop_keyboard", self._current, self._apply)
        self.add_pre_set_parameters_callback(guard.pre_set)
        self.add_on_set_parameters_callback(guard.on_set)
        self._pub = self.create_publisher(Twist, "/cmd_vel", 10)
        self._fire = self.create_client(Trigger, "/rope/fire")
        self._release = self.create_client(Trigger, "/rope/release")
        self._set_params = self.create_client(SetParameters, "/rope/set_parameters")
        self.rate = float(values["rate"])
        self._timer = self.create_timer(1.0 / self.rate, self._on_timer)

        self.hold = HoldState(float(values["key_timeout"]))
        self._console = console
        self._lock = threading.RLock()
        self._pending: List[Tuple[object, object, str, float]] = []
        self._last_axes = ZERO

    # --- parameters ------------------------------------------------------------------------
    def _current(self) -> dict:
        return {"rate": self.rate, "key_timeout": self.hold.timeout}

    def _apply(self, updates: dict) -> None:
        with self._lock:
            if "rate" in updates:
                self.rate = float(updates["rate"])
                self._timer.timer_period_ns = int(1e9 / self.rate)
            if "key_timeout" in updates:
                self.hold.timeout = float(updates["key_timeout"])
        if "rate" in updates:
            self._console.say(f"rate: {self.rate:g} Hz")
        if "key_timeout" in updates:
            self._console.say(f"key_timeout: {self.hold.timeout:g} s")

    # --- /cmd_vel ----------------------------------------------------------------------------
    def _publish(self, axes: Tuple[float, float, float]) -> None:
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.linear.z = axes
        self._pub.publish(msg)

    def refresh(self, now: float, from_timer: bool = False) -> None:
        """Publish the held state: every tick while held, at once on a change, one zero on release."""
        with self._lock:
            axes = self.hold.axes(now)
            if axes != ZERO:
                if from_timer or axes != self._last_axes:
                    self._publish(axes)
                    if not from_timer:
                        self._timer.reset()  # keep the stream evenly spaced after an immediate send
            elif self._last_axes != ZERO:
                self._publish(ZERO)
            self._last_axes = axes

    def press(self, key: str, now: float) -> bool:
        with self._lock:
            return self.hold.press(key, now)

    def seconds_to_next_expiry(self, now: float) -> Optional[float]:
        with self._lock:
            return self.hold.seconds_to_next_expiry(now)

    def stop_moving(self, wait_s: float = 0.5) -> None:
        """Release everything and publish one explicit zero Twist (used on exit)."""
        with self._lock:
            self.hold.clear()
            self._last_axes = ZERO
            self._publish(ZERO)
        try:
            self._pub.wait_for_all_acked(Duration(seconds=wait_s))
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass

    def _on_timer(self) -> None:
        now = time.monotonic()
        self.refresh(now, from_timer=True)
        self._expire_pending(now)

    # --- services ------------------------------------------------------------------------------
    def fire(self) -> None:
        self._trigger(self._fire, "fire")

    def release(self) -> None:
        self._trigger(self._release, "release")

    def set_rope_type(self, value: str) -> None:
        label = f"rope.type={value}"
        if not self._ready(self._set_params, label):
            return
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        req = SetParameters.Request(parameters=[ParameterMsg(name="rope.type", value=pv)])
        future = self._set_params.call_async(req)
        self._track(self._set_params, future, label)
        future.add_done_callback(lambda f: self._on_set_done(label, f))

    def _trigger(self, client, label: str) -> None:
        if not self._ready(client, label):
            return
        future = client.call_async(Trigger.Request())
        self._track(client, future, label)
        future.add_done_callback(lambda f: self._on_trigger_done(label, f))

    def _ready(self, client, label: str) -> bool:
        if client.service_is_ready():
            return True
        self._console.say(f"{label}: service {client.service_name} is not available (is the sim running?)")
        return False

    def _track(self, client, future, label: str) -> None:
        with self._lock:
            self._pending.append((future, client, label, time.monotonic() + SERVICE_TIMEOUT_S))

    def _expire_pending(self, now: float) -> None:
        with self._lock:
            keep = []
            for item in self._pending:
                future, client, label, deadline = item
                if future.done():
                    continue
                if now >= deadline:
                    client.remove_pending_request(future)
                    future.cancel()
                    self._console.say(f"{label}: no answer from {client.service_name} "
                                      f"within {SERVICE_TIMEOUT_S:g} s")
                else:
                    keep.append(item)
            self._pending = keep

    def _result(self, label: str, future):
        """The service response, or None after saying why there is none."""
        if future.cancelled():
            return None
        exc = future.exception()
        if exc is not None:
            self._console.say(f"{label}: call failed: {exc}")
            return None
        return future.result()

    def _on_trigger_done(self, label: str, future) -> None:
        resp = self._result(label, future)
        if resp is None:
            return
        status = "" if resp.success else " (failed)"
        self._console.say(f"{label}{status}: {resp.message}")

    def _on_set_done(self, label: str, future) -> None:
        resp = self._result(label, future)
        if resp is None:
            return
        results = resp.results
        if not results:
            self._console.say(f"{label}: no result from /rope")
        elif results[0].successful:
            self._console.say(f"{label}: set (applies to the next rope fired)")
        else:
            self._console.say(f"{label}: rejected: {results[0].reason or 'no reason given'}")
