"""Pacing of fixed steps against the wall clock for the ``sim`` node (no rclpy).

Paced: a wall-clock timer at ``physics.rate x sim.real_time_factor`` Hz (at most
:data:`MAX_TIMER_HZ`) calls :meth:`Pacer.steps_due`, which keeps a step debt (wall time elapsed x
step rate) and answers ``round(debt)`` steps, at most :data:`MAX_CATCHUP_S` of steps per tick
(at least :data:`MAX_CATCHUP_STEPS`, and that many ticks' worth above MAX_TIMER_HZ). Further
behind, the backlog is dropped instead of caught up (no spiral of death); the achieved real-time
factor in /diagnostics shows it. The window is wall time, not a step count, so a scheduling hiccup
costs no steps at a high physics.rate either.

Unpaced (``sim.unpaced``): each tick runs steps back to back for :data:`UNPACED_SLICE_S` of wall
time, then yields to the executor so input, services and parameters are served between slices.
"""
from __future__ import annotations

import math
from typing import Callable

__all__ = ["MAX_CATCHUP_STEPS", "MAX_CATCHUP_S", "MAX_TIMER_HZ", "UNPACED_SLICE_S", "UNPACED_TICK_S", "Pacer"]

MAX_CATCHUP_STEPS = 4  # fewest fixed steps one tick may run to catch up with the wall clock
MAX_CATCHUP_S = MAX_CATCHUP_STEPS / 60.0  # s of steps one tick may catch up (4 frames at 60 Hz)
MAX_TIMER_HZ = 500.0  # above this the timer stays here and each tick runs several steps
UNPACED_SLICE_S = 0.02  # s of wall time one unpaced tick steps before serving other callbacks
UNPACED_TICK_S = 0.001  # s: timer period when unpaced (a tick is due again as soon as it returns)


class Pacer:
    """Step debt against the wall clock. ``step_rate()`` gives the steps per wall second wanted
    (0 or less: unpaced); :meth:`steps_due` reads it (and the cap) once after each
    :meth:`restart`, which the session calls whenever the rate or the pacing mode changes."""

    def __init__(self, step_rate: Callable[[], float], unpaced: Callable[[], bool]):
        self.step_rate = step_rate
        self.unpaced = unpaced
        self.skipped_steps = 0
        self._debt = 0.0
        self._last_wall: float | None = None
        self._rate_cap: tuple[float, int] | None = None  # (step_rate(), max_steps_per_tick())

    def restart(self, now: float) -> None:
        """Forget the debt (after a pause, a rate change or a single step); read the rate anew."""
        self._last_wall, self._debt, self._rate_cap = now, 0.0, None

    def tick_period(self) -> float:
        """s of wall time between timer ticks."""
        if self.unpaced():
            return UNPACED_TICK_S
        return 1.0 / min(self.step_rate(), MAX_TIMER_HZ)

    def max_steps_per_tick(self) -> int:
        rate = self.step_rate()
        per_tick = max(1, math.ceil(rate / MAX_TIMER_HZ))
        return max(MAX_CATCHUP_STEPS * per_tick, math.ceil(MAX_CATCHUP_S * rate - 1e-9))

    def steps_due(self, now: float) -> int:
        """Fixed steps to run now, paced (updates the debt; drops a backlog beyond the cap)."""
        if self._last_wall is None:
            self._last_wall = now
            return 1
        if self._rate_cap is None:
            self._rate_cap = (self.step_rate(), self.max_steps_per_tick())
        rate, cap = self._rate_cap
        elapsed = now - self._last_wall
        self._last_wall = now
        debt = self._debt + elapsed * rate if elapsed > 0.0 else self._debt
        n = int(debt + 0.5)  # round half up: debt stays >= -0.5, so int() is floor() here
        if n > cap:
            self.skipped_steps += n - cap
            self._debt = 0.0
            return cap
        self._debt = debt - n
        return n
