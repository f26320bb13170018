"""Input mapping of the ``sim`` node: /cmd_vel and /joy to the avatar's held input (no rclpy).

The avatar takes (move_x, move_y, jump): move_x walks or steers (+ = right), move_y aims and reels
(+ = up, pay out), both in -1..1. Both topics feed an :class:`InputWatchdog`, which zeroes a
source silent for ``input.timeout`` s and adds the fresh ones.

/cmd_vel (geometry_msgs/Twist), chosen so both our teleop and ``teleop_twist_keyboard`` at its
defaults play: move_x = linear.x - angular.z (its j/l "turn left/right" walk left/right),
move_y = linear.y, jump while linear.z > :data:`JUMP_Z` (its t "up" sends +0.5).

/joy (sensor_msgs/Joy): move = axis value x ``joy.scale_x`` / ``joy.scale_y``. The ROS ``joy``
driver reports horizontal axes as +1 left, so ``joy.scale_x`` defaults to -1 (as
teleop_twist_joy's negative scales do); vertical axes are +1 up.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from rope_sim.core.world import INPUT_LIMIT

__all__ = ["JUMP_Z", "InputWatchdog", "check_twist", "twist_input", "joy_input", "JoyEdges"]

JUMP_Z = 0.1  # linear.z above this jumps: any "up" a keyboard teleop sends, not a stick's drift


def _number_problem(values: Sequence[Any], what: str) -> str | None:
    for v in values:
        try:
            f = float(v)
        except (TypeError, ValueError):
            return f"{what}: not a number: {v!r}"
        if not math.isfinite(f):
            return f"{what}: non-finite value {f}"
        if abs(f) > INPUT_LIMIT:
            return f"{what}: value {f:g} out of range; expected -1..1"
    return None


def check_twist(x: float, y: float, z: float, angular_z: float = 0.0) -> str | None:
    """Why a /cmd_vel (linear x, y, z and angular z) is ignored, or None when it is usable."""
    return _number_problem((x, y, z, angular_z), "cmd_vel")


def twist_input(x: float, y: float, z: float, angular_z: float = 0.0):
    """(move_x, move_y, jump) from a /cmd_vel, or a reason string to ignore it."""
    reason = check_twist(x, y, z, angular_z)
    if reason is not None:
        return reason
    mx = max(-1.0, min(1.0, float(x) - float(angular_z)))  # turning left (+angular.z) walks left
    return mx, float(y), float(z) > JUMP_Z


def joy_input(axes: Sequence[float], buttons: Sequence[int], mapping: Mapping[str, Any]):
    """(move_x, move_y, jump, fire, release) from a Joy message, or a reason string to ignore it.

    ``mapping`` holds the joy.* parameters. Arrays too short for the mapped indices, and
    non-finite or huge axes, make the whole message ignored.
    """
    ax, ay = mapping["joy.axis_x"], mapping["joy.axis_y"]
    need_axes = max(ax, ay) + 1
    if len(axes) < need_axes:
        return (f"joy: {len(axes)} axes, but joy.axis_x={ax} and joy.axis_y={ay} need at least "
                f"{need_axes}")
    bj, bf, br = mapping["joy.button_jump"], mapping["joy.button_fire"], mapping["joy.button_release"]
    need_buttons = max(bj, bf, br) + 1
    if len(buttons) < need_buttons:
        return (f"joy: {len(buttons)} buttons, but joy.button_jump/fire/release={bj}/{bf}/{br} need at "
                f"least {need_buttons}")
    problem = _number_problem((axes[ax], axes[ay]), "joy")
    if problem:
        return problem
    mx = max(-1.0, min(1.0, float(axes[ax]) * float(mapping.get("joy.scale_x", 1.0))))
    my = max(-1.0, min(1.0, float(axes[ay]) * float(mapping.get("joy.scale_y", 1.0))))
    return mx, my, bool(buttons[bj]), bool(buttons[bf]), bool(buttons[br])


class JoyEdges:
    """Rising edges of the fire and release buttons (a held button fires once)."""

    def __init__(self) -> None:
        self._held = (False, False)

    def update(self, fire: bool, release: bool) -> tuple[bool, bool]:
        was_fire, was_release = self._held
        self._held = (bool(fire), bool(release))
        return fire and not was_fire, release and not was_release


class InputWatchdog:
    """Held input per source (``cmd_vel``, ``joy``); a source silent for ``timeout`` s counts as
    zero. Fresh sources add up (then clipped to -1..1), jump is held if any source holds it."""

    def __init__(self, timeout: float):
        self.timeout = float(timeout)
        self._held: dict[str, tuple[float, float, bool, float]] = {}

    def update(self, source: str, mx: float, my: float, jump: bool, now: float) -> None:
        self._held[source] = (float(mx), float(my), bool(jump), float(now))

    def fresh(self, now: float) -> list[str]:
        return [s for s, v in self._held.items() if now - v[3] <= self.timeout]

    def held(self, now: float) -> tuple[float, float, bool]:
        if not self._held:  # (no source has sent anything: the idle sim's every step)
            return 0.0, 0.0, False
        mx = my = 0.0
        jump = False
        for source in self.fresh(now):
            x, y, j, _ = self._held[source]
            mx, my, jump = mx + x, my + y, jump or j
        return max(-1.0, min(1.0, mx)), max(-1.0, min(1.0, my)), jump

    def clear(self) -> None:
        self._held.clear()
