"""Statistics of the ``sim`` node for /diagnostics: step time, achieved real-time factor, and the
process's CPU share, each over the interval since the previous report (no rclpy)."""
from __future__ import annotations

import time
from collections import deque
from typing import Callable

__all__ = ["STATS_WINDOW", "StepStats"]

STATS_WINDOW = 600  # step times kept for the mean/max in /diagnostics


class StepStats:
    """``add(step_time)`` after each step; ``report(now, sim_t)`` returns the figures since the
    last report and starts a new interval. CPU share is the process's CPU time (every thread:
    DDS, executor, Rerun) over wall time, in % of one core."""

    def __init__(self, now: float, sim_t: float, cpu: Callable[[], float] = time.process_time):
        self.cpu = cpu
        self._times: deque = deque(maxlen=STATS_WINDOW)
        self._mark = (now, sim_t, cpu())

    def add(self, step_time: float) -> None:
        self._times.append(step_time)

    def report(self, now: float, sim_t: float) -> dict[str, float]:
        w0, t0, c0 = self._mark
        c = self.cpu()
        self._mark = (now, sim_t, c)
        times = list(self._times)
        self._times.clear()
        wall = now - w0
        return {
            "step_time_mean_ms": 1e3 * sum(times) / len(times) if times else 0.0,
            "step_time_max_ms": 1e3 * max(times) if times else 0.0,
            "rtf": (sim_t - t0) / wall if wall > 0 else 0.0,
            "cpu_percent": 100.0 * (c - c0) / wall if wall > 0 else 0.0,
        }
