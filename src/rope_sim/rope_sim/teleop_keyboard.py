"""Keyboard teleop for the rope_sim avatar: ``python -m rope_sim.teleop_keyboard``.

Reads keys from the terminal in raw mode and drives the sim node through:

- ``/cmd_vel`` (geometry_msgs/Twist): ``linear.x`` horizontal input in [-1, 1]
  (+1 = right), ``linear.y`` vertical input in [-1, 1] (+1 = up: aim up; with
  a rope attached up lengthens, down shortens), ``linear.z`` = 1.0 while jump
  is held. Published at ``rate`` Hz while any movement key is held, once as an
  explicit zero Twist when everything is released, and once more on exit.
- ``/rope/fire`` and ``/rope/release`` (std_srvs/Trigger), called
  asynchronously; the answer is printed when it arrives.
- ``/rope/set_parameters`` (rcl_interfaces/SetParameters) to set ``rope.type``
  of the ``/rope`` node.

A terminal sends only key presses and their auto-repeats, never key releases,
so a key counts as held while its presses keep arriving and is released when
none arrived for ``key_timeout`` seconds. See docs/readme/teleop.md.

The key decoding (:class:`KeyDecoder`) and the hold logic (:class:`HoldState`)
are plain Python, independent of rclpy and of the terminal.
"""
from __future__ import annotations

import os
import select
import signal
import sys
import termios
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

__all__ = ["KeyDecoder", "HoldState", "KEY_MAP_TEXT", "main"]

# ---------------------------------------------------------------------------
# Keys
# ---------------------------------------------------------------------------

# Logical keys. Movement keys (HOLD_KEYS) are level-triggered: they act while
# held. Action keys are edge-triggered: they act once per press, auto-repeats
# of a held action key are swallowed.
UP, DOWN, LEFT, RIGHT, JUMP = "up", "down", "left", "right", "jump"
FIRE, RELEASE = "fire", "release"
TYPE_SPRING, TYPE_RIGID, TYPE_STRAIGHT = "type:spring", "type:rigid", "type:straight"
QUIT, HELP = "quit", "help"

ARROWS = (UP, DOWN, LEFT, RIGHT)
HOLD_KEYS = frozenset((UP, DOWN, LEFT, RIGHT, JUMP))
OPPOSITE = {UP: DOWN, DOWN: UP, LEFT: RIGHT, RIGHT: LEFT}
ROPE_TYPES = {TYPE_SPRING: "spring", TYPE_RIGID: "rigid", TYPE_STRAIGHT: "straight"}

# Final byte of an arrow escape sequence: ESC [ A (normal cursor mode),
# ESC O A (application cursor mode), ESC [ 1 ; 2 A (with a modifier).
_ARROW_FINALS = {ord("A"): UP, ord("B"): DOWN, ord("C"): RIGHT, ord("D"): LEFT}

_CHAR_KEYS = {
    "w": UP, "s": DOWN, "a": LEFT, "d": RIGHT,
    "z": JUMP, " ": JUMP,
    "x": FIRE, "c": RELEASE,
    "1": TYPE_SPRING, "2": TYPE_RIGID, "3": TYPE_STRAIGHT,
    "q": QUIT, "h": HELP, "?": HELP,
}
_CONTROL_KEYS = {
    0x03: QUIT,  # Ctrl-C (ISIG is off in raw mode, so it arrives as a byte)
    0x04: QUIT,  # Ctrl-D
    0x1C: QUIT,  # Ctrl-\
}

ESC = 0x1B
# An ESC not completed to a sequence within this time was a lone Escape key.
ESCAPE_STALE_S = 0.05

KEY_MAP_TEXT = """\
rope_sim keyboard teleop
  Left / Right   (A / D)   walk, swing, steer in the air
  Up / Down      (W / S)   aim up / down; with a rope: Up lengthens, Down shortens
  two arrows               diagonal (e.g. Right + Up)
  Z  (Space)               jump
  X                        fire the rope (in the held arrow direction, else facing)
  C                        release the rope
  1 / 2 / 3                next rope type: spring / rigid / straight
  H  (?)                   show this key map
  Q  (Ctrl-C)              quit
A key counts as held while the terminal's auto-repeat keeps sending it; it is
released {timeout:.2f} s after the last repeat (parameter key_timeout)."""


class KeyDecoder:
    """Turn raw terminal bytes into logical key names.

    Escape sequences may arrive split over several reads; an incomplete one is
    kept until the next :meth:`feed`, and dropped by :meth:`flush_stale` once
    it is older than ``ESCAPE_STALE_S`` (a lone Escape press). Unknown keys
    and sequences are ignored.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._pending_since: Optional[float] = None

    @property
    def pending(self) -> bool:
        return bool(self._buf)

    def feed(self, data: bytes, now: float) -> List[str]:
        self._buf += data
        keys: List[str] = []
        buf = self._buf
        i = 0
        n = len(buf)
        while i < n:
            b = buf[i]
            if b != ESC:
                key = _CONTROL_KEYS.get(b)
                if key is None and b < 0x80:
                    key = _CHAR_KEYS.get(chr(b).lower())
                if key is not None:
                    keys.append(key)
                i += 1
                continue
            if i + 1 >= n:
                break  # lone ESC so far: wait for more
            intro = buf[i + 1]
            if intro == ord("["):
                # CSI: parameter/intermediate bytes 0x20..0x3f, then a final byte 0x40..0x7e.
                j = i + 2
                while j < n and 0x20 <= buf[j] <= 0x3F:
                    j += 1
                if j >= n:
                    break  # incomplete
                key = _ARROW_FINALS.get(buf[j])
                if key is not None:
                    keys.append(key)
                i = j + 1
            elif intro == ord("O"):
                # SS3 (application cursor mode): ESC O <final>
                if i + 2 >= n:
                    break
                key = _ARROW_FINALS.get(buf[i + 2])
                if key is not None:
                    keys.append(key)
                i += 3
            else:
                # ESC then something else: a lone Escape (or Alt+key); drop the ESC.
                i += 1
        del buf[:i]
        if buf:
            if self._pending_since is None:
                self._pending_since = now
        else:
            self._pending_since = None
        return keys

    def flush_stale(self, now: float) -> List[str]:
        """Drop an incomplete escape sequence that waited too long; decode what follows it."""
        if not self._buf or self._pending_since is None:
            return []
        if now - self._pending_since < ESCAPE_STALE_S:
            return []
        rest = bytes(self._buf[1:])  # drop the leading ESC
        self._buf.clear()
        self._pending_since = None
        return self.feed(rest, now)


class HoldState:
    """Which keys count as held, given only press events (no key-up events).

    - A key is held until ``timeout`` seconds after its last refresh.
    - Pressing an arrow drops the opposite arrow (the latest wins).
    - Chords: a terminal auto-repeats only the most recently pressed key, so
      while Right is held and Up is pressed, only Up keeps arriving. Every
      press therefore also refreshes the arrows already held, so Right + Up
      stays a diagonal as long as Up repeats. Jump and action keys are kept
      alive only by their own presses (a tapped Z must not stick).
    - Action keys (fire, release, rope types) report an edge only on the
      first press; auto-repeats within ``timeout`` are swallowed.
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = float(timeout)
        self._last: Dict[str, float] = {}

    def _expire(self, now: float) -> None:
        dead = [k for k, t in self._last.items() if now - t >= self.timeout]
        for k in dead:
            del self._last[k]

    def press(self, key: str, now: float) -> bool:
        """Register a press of ``key``; return True if it was not already held (an edge)."""
        self._expire(now)
        edge = key not in self._last
        opposite = OPPOSITE.get(key)
        if opposite is not None:
            self._last.pop(opposite, None)
        for k in self._last:
            if k in ARROWS:
                self._last[k] = now
        self._last[key] = now
        return edge

    def clear(self) -> None:
        self._last.clear()

    def held(self, now: float) -> frozenset:
        self._expire(now)
        return frozenset(self._last)

    def axes(self, now: float) -> Tuple[float, float, float]:
        """(x, y, jump) of the held movement keys."""
        h = self.held(now)
        x = (1.0 if RIGHT in h else 0.0) - (1.0 if LEFT in h else 0.0)
        y = (1.0 if UP in h else 0.0) - (1.0 if DOWN in h else 0.0)
        z = 1.0 if JUMP in h else 0.0
        return (x, y, z)

    def seconds_to_next_expiry(self, now: float) -> Optional[float]:
        if not self._last:
            return None
        return max(0.0, min(self._last.values()) + self.timeout - now)


ZERO = (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------
# Terminal
# ---------------------------------------------------------------------------

class RawTerminal:
    """Put a tty into raw-ish input mode and always put it back.

    Input: no line buffering, no echo, no signal keys (Ctrl-C arrives as
    0x03), no flow control. Output processing (OPOST) is kept, so ``\\n``
    still starts a new line.
    """

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._saved: Optional[list] = None

    def enter(self) -> None:
        self._saved = termios.tcgetattr(self.fd)
        mode = termios.tcgetattr(self.fd)
        mode[0] &= ~(termios.IXON | termios.IXOFF)  # iflag
        mode[3] &= ~(termios.ICANON | termios.ECHO | termios.ISIG | termios.IEXTEN)  # lflag
        mode[6][termios.VMIN] = 1
        mode[6][termios.VTIME] = 0
        termios.tcsetattr(self.fd, termios.TCSADRAIN, mode)

    def restore(self) -> None:
        saved, self._saved = self._saved, None
        if saved is None:
            return
        try:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, saved)
        except (termios.error, OSError):
            pass  # the terminal is gone (SIGHUP): nothing left to restore


class Console:
    """Thread-safe line output that survives a vanished terminal."""

    def __init__(self, stream=None) -> None:
        self._stream = stream if stream is not None else sys.stdout
        self._lock = threading.Lock()
        self._dead = False

    def say(self, text: str) -> None:
        with self._lock:
            if self._dead:
                return
            try:
                self._stream.write(text + "\n")
                self._stream.flush()
            except (OSError, ValueError):
                self._dead = True


# ---------------------------------------------------------------------------
# ROS node
# ---------------------------------------------------------------------------

SERVICE_TIMEOUT_S = 3.0


def _make_node_class():
    """Build the Node subclass lazily so that importing this module needs no rclpy."""
    from geometry_msgs.msg import Twist
    from rcl_interfaces.msg import (FloatingPointRange, Parameter as ParameterMsg, ParameterDescriptor,
                                    ParameterType, ParameterValue)
    from rcl_interfaces.srv import SetParameters
    from rclpy.duration import Duration
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    class TeleopKeyboard(Node):
        def __init__(self, console: Console) -> None:
            super().__init__("teleop_keyboard")
            self._console = console
            self._lock = threading.RLock()
            self.declare_parameter("rate", 20.0, ParameterDescriptor(
                description="Publish rate of /cmd_vel while a key is held [Hz].",
                floating_point_range=[FloatingPointRange(from_value=1.0, to_value=100.0, step=0.0)]))
            self.declare_parameter("key_timeout", 0.6, ParameterDescriptor(
                description="A key is released when no auto-repeat of it arrived for this long [s]. "
                            "Must exceed the terminal's initial auto-repeat delay (about 0.5 s).",
                floating_point_range=[FloatingPointRange(from_value=0.05, to_value=5.0, step=0.0)]))
            self.rate = float(self.get_parameter("rate").value)
            self.hold = HoldState(float(self.get_parameter("key_timeout").value))

            self._pub = self.create_publisher(Twist, "/cmd_vel", 10)
            self._fire = self.create_client(Trigger, "/rope/fire")
            self._release = self.create_client(Trigger, "/rope/release")
            self._set_params = self.create_client(SetParameters, "/rope/set_parameters")
            self._pending: List[Tuple[object, object, str, float]] = []
            self._last_axes = ZERO
            self._timer = self.create_timer(1.0 / self.rate, self._on_timer)
            self.add_post_set_parameters_callback(self._on_params_set)
            self._Twist = Twist
            self._Trigger = Trigger
            self._SetParameters = SetParameters
            self._ParameterMsg = ParameterMsg
            self._ParameterValue = ParameterValue
            self._ParameterType = ParameterType
            self._Duration = Duration

        # -- parameters ----------------------------------------------------
        def _on_params_set(self, params) -> None:
            for p in params:
                if p.name == "rate":
                    with self._lock:
                        self.rate = float(p.value)
                        self._timer.timer_period_ns = int(1e9 / self.rate)
                    self._console.say(f"rate: {self.rate:g} Hz")
                elif p.name == "key_timeout":
                    with self._lock:
                        self.hold.timeout = float(p.value)
                    self._console.say(f"key_timeout: {float(p.value):g} s")

        # -- cmd_vel ---------------------------------------------------------
        def _publish(self, axes: Tuple[float, float, float]) -> None:
            msg = self._Twist()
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
                self._pub.wait_for_all_acked(self._Duration(seconds=wait_s))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass

        def _on_timer(self) -> None:
            now = time.monotonic()
            self.refresh(now, from_timer=True)
            self._expire_pending(now)

        # -- services ----------------------------------------------------------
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

        def _ready(self, client, label: str) -> bool:
            if client.service_is_ready():
                return True
            self._console.say(f"{label}: service {client.service_name} is not available (is the sim running?)")
            return False

        def _trigger(self, client, label: str) -> None:
            if not self._ready(client, label):
                return
            future = client.call_async(self._Trigger.Request())
            self._track(client, future, label)
            future.add_done_callback(lambda f: self._on_trigger_done(label, f))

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

        def fire(self) -> None:
            self._trigger(self._fire, "fire")

        def release(self) -> None:
            self._trigger(self._release, "release")

        def set_rope_type(self, value: str) -> None:
            label = f"rope.type={value}"
            if not self._ready(self._set_params, label):
                return
            pv = self._ParameterValue(type=self._ParameterType.PARAMETER_STRING, string_value=value)
            req = self._SetParameters.Request(parameters=[self._ParameterMsg(name="rope.type", value=pv)])
            future = self._set_params.call_async(req)
            self._track(self._set_params, future, label)
            future.add_done_callback(lambda f: self._on_set_done(label, f))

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

    return TeleopKeyboard


# ---------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------

NOT_A_TTY_MESSAGE = (
    "teleop_keyboard needs an interactive terminal: stdin is not a tty.\n"
    "Run it directly in a terminal (python -m rope_sim.teleop_keyboard or ros2 run rope_sim teleop_keyboard),\n"
    "not with input from a pipe or file; from a launch file give it its own terminal "
    "(prefix='xterm -e')."
)

_STOP_SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s)


def _stdin_tty_fd() -> Optional[int]:
    try:
        fd = sys.stdin.fileno()
    except (AttributeError, ValueError, OSError):
        return None
    return fd if os.isatty(fd) else None


def _key_loop(fd: int, wake_fd: int, node, console: Console, stop: Dict[str, Optional[str]]) -> None:
    decoder = KeyDecoder()
    actions: Dict[str, Callable[[], None]] = {
        FIRE: node.fire,
        RELEASE: node.release,
        HELP: lambda: console.say(KEY_MAP_TEXT.format(timeout=node.hold.timeout)),
    }
    for key, value in ROPE_TYPES.items():
        actions[key] = (lambda v=value: node.set_rope_type(v))

    while stop["reason"] is None:
        now = time.monotonic()
        wait = node.seconds_to_next_expiry(now)
        wait = 0.25 if wait is None else min(wait + 0.001, 0.25)
        if decoder.pending:
            wait = min(wait, ESCAPE_STALE_S)
        try:
            readable, _, _ = select.select([fd, wake_fd], [], [], wait)
        except InterruptedError:  # pragma: no cover - PEP 475 retries; kept for safety
            readable = []
        if stop["reason"] is not None:
            break
        now = time.monotonic()
        keys: List[str] = []
        if wake_fd in readable:
            try:
                os.read(wake_fd, 512)
            except OSError:
                pass
        if fd in readable:
            try:
                data = os.read(fd, 1024)
            except OSError:
                data = b""
            if not data:
                stop["reason"] = "terminal closed"
                break
            keys = decoder.feed(data, now)
        keys += decoder.flush_stale(now)
        for key in keys:
            if key == QUIT:
                stop["reason"] = "quit"
                break
            edge = node.press(key, now)
            if key in HOLD_KEYS:
                continue
            if edge and key in actions:
                actions[key]()
        node.refresh(now)


def main(argv: Optional[List[str]] = None) -> int:
    """Run the teleop; return the exit code (also used by ``python -m``)."""
    fd = _stdin_tty_fd()
    if fd is None:
        print(NOT_A_TTY_MESSAGE, file=sys.stderr)
        return 2

    from rope_sim.adapters.ros_env import ensure_loopback_env
    ensure_loopback_env()

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    console = Console()
    stop: Dict[str, Optional[str]] = {"reason": None}

    def on_signal(signum, _frame):
        if stop["reason"] is None:
            stop["reason"] = signal.Signals(signum).name

    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    old_handlers = {s: signal.signal(s, on_signal) for s in _STOP_SIGNALS}
    old_wakeup = signal.set_wakeup_fd(wake_w)

    terminal = RawTerminal(fd)
    node = executor = spinner = None
    initialized = False
    try:
        terminal.enter()
        # rclpy's own SIGINT/SIGTERM handlers would shut the context down under our feet.
        rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
        initialized = True
        node = _make_node_class()(console)
        if node.hold.timeout < 0.5:
            node.get_logger().warning(
                f"key_timeout {node.hold.timeout:g} s is below the usual auto-repeat delay (~0.5 s): "
                "held keys will drop out between the first press and the first repeat")
        executor = SingleThreadedExecutor()
        executor.add_node(node)

        def spin():
            try:
                executor.spin()
            except ExternalShutdownException:
                pass

        spinner = threading.Thread(target=spin, name="teleop_spin", daemon=True)
        spinner.start()
        console.say(KEY_MAP_TEXT.format(timeout=node.hold.timeout))
        console.say(f"teleop_keyboard ready: /cmd_vel at {node.rate:g} Hz, key_timeout {node.hold.timeout:g} s")
        _key_loop(fd, wake_r, node, console, stop)
    finally:
        terminal.restore()
        if node is not None:
            node.stop_moving()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()
        if initialized:
            rclpy.try_shutdown()
        signal.set_wakeup_fd(old_wakeup)
        for s, h in old_handlers.items():
            signal.signal(s, h)
        os.close(wake_r)
        os.close(wake_w)
    console.say(f"teleop_keyboard: stopped ({stop['reason']}), sent a zero /cmd_vel")
    return 0


if __name__ == "__main__":
    sys.exit(main())
