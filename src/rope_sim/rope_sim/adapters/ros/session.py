"""The running simulation that the /world and /rope nodes of the ``sim`` process share (no rclpy).

:class:`SimSession` owns the one :class:`~rope_sim.core.world.World` (the rope's bodies live in the
avatar's pymunk space) and ties together the jobs kept in their own modules: pacing
(:mod:`.pacing`), input (:mod:`.inputs`), the parameter split (:mod:`.param_split`), level changes
(:mod:`.world_swap`), recording (:mod:`.recording`) and statistics (:mod:`.step_stats`). The nodes
only translate: messages and service calls in, messages out.

Service requests. turtlesim queues requests and applies them on its next tick. Here every
callback (timer, subscriptions, services) runs on one executor thread, so a request handled in its
service callback already runs *between* two ticks, never during one, and its response can report
the real outcome (the attach point of a fire, "no rope" for a release). So requests are applied at
once: the same ordering as a queue drained at the start of the next tick, minus the latency.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from rope_sim.core.level import Level
from rope_sim.core.world import FireResult, World

from .inputs import InputWatchdog, JoyEdges, joy_input, twist_input
from .pacing import UNPACED_SLICE_S, Pacer
from .param_split import ParamUpdate, current_values, split
from .recording import Recording
from .step_stats import StepStats
from .world_swap import level_loaded_event, replacement_world

__all__ = ["SimSession", "StepReport"]


class _NullLog:
    def debug(self, *a, **k): pass
    def info(self, *a, **k): pass
    def warning(self, *a, **k): pass
    def error(self, *a, **k): pass


@dataclass
class StepReport:
    ok: bool
    message: str


class SimSession:
    """One World, stepped in real time (or unpaced), shared by the /world and /rope nodes.

    ``values`` holds every table parameter in effect (both nodes, both scopes). Listeners:
    ``on_state(events)`` after a step or a state change while paused (publish state and events);
    ``on_level()`` after the level (and World object) was replaced; ``on_timing()`` when the step
    rate or pacing mode changed (the timer then follows ``tick_period()``).
    """

    def __init__(self, level: Level, values: Mapping[str, Any], log=None,
                 wall: Callable[[], float] = time.monotonic):
        self.log = log or _NullLog()
        self.wall = wall
        core_values, self.ros = split(values)
        self.level = level
        self.world = World(level, core_values)
        self.watchdog = InputWatchdog(self.ros["input.timeout"])
        self.pacer = Pacer(self.step_rate, self.unpaced)
        self.recording = Recording(self.log)
        self.stats_window = StepStats(self.wall(), self.world.t)
        self.paused = False
        self.on_state: list[Callable[[list], None]] = []
        self.on_level: list[Callable[[], None]] = []
        self.on_timing: list[Callable[[], None]] = []
        self._joy_edges = JoyEdges()
        self._extra_events: list = []  # events of the sim itself (level_loaded), not the World's

    # --- timing -------------------------------------------------------------------------------
    def unpaced(self) -> bool:
        return bool(self.ros.get("sim.unpaced", False))

    def step_rate(self) -> float:
        """Fixed steps per wall second wanted: physics.rate x sim.real_time_factor (paced)."""
        return float(self.world.params["physics.rate"]) * float(self.ros["sim.real_time_factor"])

    def tick_period(self) -> float:
        """s of wall time between the timer's calls of :meth:`tick`."""
        return self.pacer.tick_period()

    def tick_rate(self) -> float:
        return 1.0 / self.tick_period()

    def max_steps_per_tick(self) -> int:
        return self.pacer.max_steps_per_tick()

    @property
    def skipped_steps(self) -> int:
        return self.pacer.skipped_steps

    def tick(self, now: float | None = None) -> int:
        """Run the steps due at wall time ``now``; returns how many ran (0 while paused)."""
        now = self.wall() if now is None else now
        if self.paused:
            self.pacer.restart(now)
            return 0
        if self.unpaced():
            return self._run_slice(now)
        n = self.pacer.steps_due(now)
        for _ in range(n):
            self._step(now)
        return n

    def _run_slice(self, now: float) -> int:
        end, n = now + UNPACED_SLICE_S, 0
        while True:
            self._step(now)
            n += 1
            now = self.wall()
            if now >= end or self.paused or not self.unpaced():
                return n

    def _step(self, now: float) -> None:
        self._apply_input(now)
        t0 = time.perf_counter()
        self.world.step()
        took = time.perf_counter() - t0
        self.stats_window.add(took)
        events = self._pop_events()
        if self.recording.observer is not None:
            self.recording.step(self.world, events, took)
        for fn in self.on_state:
            fn(events)

    # --- input --------------------------------------------------------------------------------
    def _apply_input(self, now: float) -> None:
        mx, my, jump = self.watchdog.held(now)
        reason = self.world.set_input(mx, my, jump)
        if reason:  # cannot happen for checked input; keep the world's last input then
            self.log.warning(f"input ignored: {reason}", throttle_duration_sec=2.0)

    def on_cmd_vel(self, x: float, y: float, z: float, now: float | None = None,
                   angular_z: float = 0.0) -> str | None:
        """Take a /cmd_vel; returns why it was ignored, or None."""
        got = twist_input(x, y, z, angular_z)
        if isinstance(got, str):
            return got
        now = self.wall() if now is None else now
        self.watchdog.update("cmd_vel", *got, now)
        return None

    def on_joy(self, axes: Sequence[float], buttons: Sequence[int], now: float | None = None):
        """Take a /joy; returns (reason or None, list of fire/release outcomes as text)."""
        got = joy_input(axes, buttons, self.ros)
        if isinstance(got, str):
            return got, []
        now = self.wall() if now is None else now
        mx, my, jump, fire, release = got
        self.watchdog.update("joy", mx, my, jump, now)
        fire_now, release_now = self._joy_edges.update(fire, release)
        done = []
        if fire_now:
            done.append("fire: " + self.fire(now).message())
        if release_now:
            done.append("release: " + self.release().message)
        return None, done

    # --- commands (called from service callbacks, between ticks) -------------------------------
    def fire(self, now: float | None = None) -> FireResult:
        self._apply_input(self.wall() if now is None else now)  # aim from the input held now
        result = self.world.fire()
        self._after_command()
        return result

    def release(self) -> StepReport:
        ok = self.world.release()
        self._after_command()
        return StepReport(True, "released") if ok else StepReport(False, "no rope")

    def reset(self) -> StepReport:
        self.world.reset()
        self.watchdog.clear()
        self._after_command()
        x, y = self.world.spawn
        return StepReport(True, f"reset: avatar at ({x:.3f}, {y:.3f}) m, no rope")

    def set_paused(self, paused: bool) -> StepReport:
        was, self.paused = self.paused, bool(paused)
        self.pacer.restart(self.wall())
        if paused:
            return StepReport(True, "already paused" if was else f"paused at t = {self.world.t:.3f} s")
        return StepReport(True, f"resumed at t = {self.world.t:.3f} s" if was else "already running")

    def step_once(self) -> StepReport:
        if not self.paused:
            return StepReport(False, "rejected: not paused (call /world/pause with data: true first)")
        self._step(self.wall())
        return StepReport(True, f"stepped to t = {self.world.t:.6f} s")

    def _after_command(self) -> None:
        # Running: the events go out with the next step. Paused: there is no next step soon, so
        # publish them (and the changed state) now; the recording gets them with the next step.
        if self.paused:
            events = self._pop_events()
            self.recording.hold_events(events)
            self._notify_state(events)

    def _pop_events(self) -> list:
        events = self.world.pop_events()
        if self._extra_events:
            events, self._extra_events = self._extra_events + events, []
        return events

    def _notify_state(self, events: list) -> None:
        for fn in self.on_state:
            fn(events)

    # --- parameters -----------------------------------------------------------------------------
    def current(self, node: str) -> dict[str, Any]:
        """The values in effect of the parameters ``node`` owns."""
        return current_values(node, self.ros, self.world.params)

    def set_params(self, updates: Mapping[str, Any]) -> None:
        """Apply checked parameter updates of either node, all or nothing.

        Raises ParamError/ValueError (with the reason) and changes nothing when rejected. A
        ``level`` update loads that file and replaces the World (a reset at the same sim time).
        """
        update = ParamUpdate.check(updates, self.world.params)
        old_timing = (self.step_rate(), self.unpaced())
        if update.level is not None:
            self._replace_world(update.level, update.merged_core)
        elif update.core:
            self.world.set_params(update.core)
        self.ros.update(update.ros)
        self.watchdog.timeout = float(self.ros["input.timeout"])
        for name in update.ros:
            if name.startswith("record."):
                self.log.warning(f"{name} takes effect when sim starts; restart sim to record with it")
        if (self.step_rate(), self.unpaced()) != old_timing:
            self.pacer.restart(self.wall())
            for fn in self.on_timing:
                fn()
        self._after_command()

    def _replace_world(self, level: Level, core_values: Mapping[str, Any]) -> None:
        old = self.world
        world = replacement_world(old, level, core_values)
        self.recording.level_changed(old)
        self.level, self.world = level, world
        self.watchdog.clear()
        self._extra_events.append(level_loaded_event(world, level))
        for fn in self.on_level:
            fn()

    # --- recording ----------------------------------------------------------------------------
    def start_recording(self) -> str | None:
        """Start the Rerun recording from record.path / record.live; see :mod:`.recording`."""
        return self.recording.start(self.ros, self.world)

    @property
    def observer(self):
        return self.recording.observer

    def close(self) -> None:
        """End the recording (flushes the file)."""
        self.recording.close(self.world)

    # --- diagnostics ----------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Step time mean/max (ms), achieved real-time factor and CPU share since the last call."""
        window = self.stats_window.report(self.wall(), self.world.t)
        counts = self.world.counts()
        rope = self.world.rope
        return {
            "sim_time_s": float(self.world.t),
            "steps": int(self.world.steps),
            "step_time_mean_ms": window["step_time_mean_ms"],
            "step_time_max_ms": window["step_time_max_ms"],
            "rtf": window["rtf"],
            "rtf_target": 0.0 if self.unpaced() else float(self.ros["sim.real_time_factor"]),
            "unpaced": self.unpaced(),
            "cpu_percent": window["cpu_percent"],
            "physics_rate_hz": int(self.world.params["physics.rate"]),
            "skipped_steps": int(self.skipped_steps),
            "bodies": int(counts["bodies"]),
            "shapes": int(counts["shapes"]),
            "constraints": int(counts["constraints"]),
            "rope": rope.kind if rope is not None else "none",
            "next_rope_type": str(self.world.params["rope.type"]),
            "paused": bool(self.paused),
            "level": str(self.ros["level"]),
            "recording": self.recording.active,
        }
