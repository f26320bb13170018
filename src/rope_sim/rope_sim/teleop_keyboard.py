"""The ``teleop_keyboard`` executable: drive the sim's avatar from a terminal.

    teleop_keyboard                       # or: python -m rope_sim.teleop_keyboard
    teleop_keyboard --ros-args -p rate:=30.0 -p key_timeout:=0.8

Arrows (or WASD) walk, aim and reel, Z or Space jumps, X fires the rope, C releases it, 1/2/3
choose the next rope type, H shows the key map, Q or Ctrl-C quits. The node is
:class:`rope_sim.adapters.ros.teleop_node.TeleopKeyboardNode` (its topics, services and
parameters are listed there), the keys and the terminal are :mod:`rope_sim.adapters.keyboard`,
and start-up and shutdown are :class:`rope_sim.adapters.ros.spin.RosProcess`, as for ``sim``: the
node spins in a background thread while this one reads the terminal. Q, Ctrl-C, SIGINT, SIGTERM,
SIGHUP or a closed terminal end it with the terminal restored, one zero /cmd_vel sent and exit
status 0; stdin that is not a terminal or an invalid parameter exits with status 2. See
docs/playing.md.
"""
from __future__ import annotations

import os
import signal
import sys
from typing import List, Optional

from rope_sim.adapters.keyboard import (KEY_MAP_TEXT, NOT_A_TTY_MESSAGE, Console, RawTerminal,
                                        run_key_loop, stdin_tty_fd)

__all__ = ["main"]

# Below this a held key drops out between its first press and the terminal's first auto-repeat.
USUAL_REPEAT_DELAY_S = 0.5


class _Hangup:
    """SIGHUP (the terminal went away) ends the teleop like SIGINT/SIGTERM do in RosProcess."""

    def __init__(self, ros) -> None:
        self.ros = ros
        self.seen = False
        self._old = None

    def __call__(self, signum, frame) -> None:
        self.seen = True
        self.ros.request_stop()

    def __enter__(self) -> "_Hangup":
        self._old = signal.signal(signal.SIGHUP, self)
        return self

    def __exit__(self, *exc) -> None:
        signal.signal(signal.SIGHUP, self._old)


def main(argv: Optional[List[str]] = None) -> int:
    """Run the teleop; return the exit status (also used by ``python -m``)."""
    fd = stdin_tty_fd()
    if fd is None:
        print(NOT_A_TTY_MESSAGE, file=sys.stderr)
        return 2
    from rope_sim.adapters.ros.spin import RosProcess

    ros = RosProcess(sys.argv if argv is None else argv)  # SIGINT/SIGTERM held from here
    from rope_sim.adapters.ros_env import ensure_loopback_env

    ensure_loopback_env("teleop_keyboard")  # before rclpy.init: DDS stays on 127.0.0.1
    wake_r, wake_w = os.pipe()  # a signal's wakeup byte ends the key loop's select()
    for end in (wake_r, wake_w):
        os.set_blocking(end, False)
    old_wakeup = signal.set_wakeup_fd(wake_w)
    try:
        with _Hangup(ros) as hangup:
            return _run(ros, fd, wake_r, hangup)
    finally:
        signal.set_wakeup_fd(old_wakeup)
        os.close(wake_r)
        os.close(wake_w)


def _run(ros, fd: int, wake_fd: int, hangup: _Hangup) -> int:
    console = Console()
    terminal = RawTerminal(fd)
    reason = None
    try:
        terminal.enter()
        with ros:
            from rope_sim.adapters.ros.spin import make_executor
            from rope_sim.adapters.ros.teleop_node import TeleopKeyboardNode
            from rope_sim.core.params import ParamError

            try:
                node = ros.own(TeleopKeyboardNode(console))
            except ParamError as exc:
                terminal.restore()
                sys.stderr.write(f"[teleop_keyboard] error: {exc}\n")
                return 2
            if node.hold.timeout < USUAL_REPEAT_DELAY_S:
                node.get_logger().warning(
                    f"key_timeout {node.hold.timeout:g} s is below the usual auto-repeat delay "
                    f"(~{USUAL_REPEAT_DELAY_S:g} s): held keys will drop out between the first press "
                    "and the first repeat")
            # The single-threaded executor rebuilds its wait set on every spin, so the timer
            # period that `rate` changes and the resets refresh() makes from this thread take
            # effect at once (as before the shared helper; not verified with EventsExecutor).
            ros.start(node, executor=make_executor("single"))
            console.say(KEY_MAP_TEXT.format(timeout=node.hold.timeout))
            console.say(f"teleop_keyboard ready: /cmd_vel at {node.rate:g} Hz, "
                        f"key_timeout {node.hold.timeout:g} s")
            try:
                reason = run_key_loop(fd, wake_fd, node, console, lambda: _stop_reason(ros, hangup))
            finally:
                terminal.restore()
                node.stop_moving()
    finally:
        terminal.restore()
    console.say(f"teleop_keyboard: stopped ({reason}), sent a zero /cmd_vel")
    return 0


def _stop_reason(ros, hangup: _Hangup) -> Optional[str]:
    if ros.signum is not None:
        return signal.Signals(ros.signum).name
    if hangup.seen:
        return "SIGHUP"
    if ros.stopping:
        return "stopped"
    import rclpy

    return None if rclpy.ok() else "ROS shut down"


if __name__ == "__main__":
    sys.exit(main())
