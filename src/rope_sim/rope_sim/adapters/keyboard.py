"""The keyboard side of ``teleop_keyboard``: terminal keys in, held axes and actions out (no rclpy).

A terminal sends only key presses and their auto-repeats, never key releases, so a key counts as
held while its presses keep arriving and is released when none arrived for ``key_timeout``
seconds (:class:`HoldState`). :class:`KeyDecoder` turns raw bytes (arrows in both cursor modes,
WASD, action keys) into key names; :class:`RawTerminal` puts the tty in raw mode and back;
:func:`run_key_loop` reads the terminal and drives a target (the ROS node) through its
``press``/``refresh``/``fire``/``release``/``set_rope_type`` methods. See docs/playing.md.
"""
from __future__ import annotations

import os
import select
import sys
import termios
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

__all__ = ["KeyDecoder", "HoldState", "RawTerminal", "Console", "KEY_MAP_TEXT", "ZERO",
           "NOT_A_TTY_MESSAGE", "stdin_tty_fd", "run_key_loop"]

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


NOT_A_TTY_MESSAGE = (
    "teleop_keyboard needs an interactive terminal: stdin is not a tty.\n"
    "Run it directly in a terminal (python -m rope_sim.teleop_keyboard or ros2 run rope_sim teleop_keyboard),\n"
    "not with input from a pipe or file; from a launch file give it its own terminal "
    "(prefix='xterm -e')."
)


def stdin_tty_fd() -> Optional[int]:
    """The file descriptor of stdin when it is a terminal, else None."""
    try:
        fd = sys.stdin.fileno()
    except (AttributeError, ValueError, OSError):
        return None
    return fd if os.isatty(fd) else None


# ---------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------

def run_key_loop(fd: int, wake_fd: int, node, console: Console,
                 stop_reason: Callable[[], Optional[str]]) -> str:
    """Read keys from ``fd`` and drive ``node`` until a quit key, a closed terminal or
    ``stop_reason()`` (polled, e.g. a signal) ends it; returns why it ended. ``wake_fd`` is read
    and discarded: a byte on it (a signal's wakeup) only makes the loop look at ``stop_reason``."""
    decoder = KeyDecoder()
    actions: Dict[str, Callable[[], None]] = {
        FIRE: node.fire,
        RELEASE: node.release,
        HELP: lambda: console.say(KEY_MAP_TEXT.format(timeout=node.hold.timeout)),
    }
    for key, value in ROPE_TYPES.items():
        actions[key] = (lambda v=value: node.set_rope_type(v))

    while True:
        reason = stop_reason()
        if reason is not None:
            return reason
        now = time.monotonic()
        wait = node.seconds_to_next_expiry(now)
        wait = 0.25 if wait is None else min(wait + 0.001, 0.25)
        if decoder.pending:
            wait = min(wait, ESCAPE_STALE_S)
        try:
            readable, _, _ = select.select([fd, wake_fd], [], [], wait)
        except InterruptedError:  # pragma: no cover - PEP 475 retries; kept for safety
            readable = []
        reason = stop_reason()
        if reason is not None:
            return reason
        now = time.monotonic()
        keys = _read_keys(fd, wake_fd, readable, decoder, now)
        if keys is None:
            return "terminal closed"
        for key in keys:
            if key == QUIT:
                node.refresh(now)
                return "quit"
            edge = node.press(key, now)
            if key in HOLD_KEYS:
                continue
            if edge and key in actions:
                actions[key]()
        node.refresh(now)


def _read_keys(fd: int, wake_fd: int, readable: list, decoder: KeyDecoder, now: float) -> Optional[List[str]]:
    """The keys that arrived (none after a mere wakeup), or None once the terminal closed."""
    if wake_fd in readable:
        try:
            os.read(wake_fd, 512)
        except OSError:
            pass
    keys: List[str] = []
    if fd in readable:
        try:
            data = os.read(fd, 1024)
        except OSError:
            data = b""
        if not data:
            return None
        keys = decoder.feed(data, now)
    return keys + decoder.flush_stale(now)
