"""The stepping object both ROS nodes of the ``sim`` process share (no rclpy in here).

:class:`SimCore` owns the one :class:`~rope_sim.core.world.World` (the rope's bodies live in the
avatar's pymunk space), the input watchdog, pause/step, the pacing of fixed steps against the
wall clock, and the optional Rerun observer. The ROS nodes only translate: messages and service
calls in, messages out.

Service requests. turtlesim queues requests and applies them on its next tick. Here every
callback (timer, subscriptions, services) runs in one SingleThreadedExecutor thread, so a
request handled inside its service callback already runs *between* two ticks, never during
one, and its response can report the real outcome (the attach point of a fire, "no rope" for a
release). So requests are applied at once, which is the same ordering as a queue drained at the
start of the next tick, minus the latency.

Pacing. :meth:`SimCore.tick` is called by a wall-clock timer at ``physics.rate *
sim.real_time_factor`` Hz. It keeps a step debt (wall time elapsed x rate x factor) and runs
``round(debt)`` fixed steps of ``1/physics.rate`` s, at most :data:`MAX_CATCHUP_STEPS` (the
timer never runs faster than :data:`MAX_TIMER_HZ`; above that each tick runs proportionally more
steps and the cap grows with it). When it falls further behind, the backlog is dropped instead of caught up (no spiral of death); the
achieved real-time factor (in /diagnostics) then shows it.
"""
from __future__ import annotations

import math
import os
import re
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence
from urllib.parse import urlparse

from rope_sim.core import params as P
from rope_sim.core.level import Level, LevelError, load_level
from rope_sim.core.world import INPUT_LIMIT, FireResult, World

__all__ = [
    "MAX_CATCHUP_STEPS",
    "InputWatchdog",
    "check_twist",
    "joy_input",
    "check_record_path",
    "check_live_spec",
    "resolve_level",
    "SimCore",
]

MAX_CATCHUP_STEPS = 4  # most fixed steps one tick may run to catch up with the wall clock
MAX_TIMER_HZ = 500.0  # above this the timer stays here and each tick runs several steps
STATS_WINDOW = 600  # step times kept for the mean/max in /diagnostics


class _NullLog:
    def debug(self, *a, **k): pass
    def info(self, *a, **k): pass
    def warning(self, *a, **k): pass
    def error(self, *a, **k): pass


# --- input -------------------------------------------------------------------------------------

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


def check_twist(x: float, y: float, z: float) -> str | None:
    """Why a /cmd_vel (linear x, y, z) is ignored, or None when it is usable."""
    return _number_problem((x, y, z), "cmd_vel")


def joy_input(axes: Sequence[float], buttons: Sequence[int], mapping: Mapping[str, int]):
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
    return float(axes[ax]), float(axes[ay]), bool(buttons[bj]), bool(buttons[bf]), bool(buttons[br])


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
        mx = my = 0.0
        jump = False
        for source in self.fresh(now):
            x, y, j, _ = self._held[source]
            mx, my, jump = mx + x, my + y, jump or j
        return max(-1.0, min(1.0, mx)), max(-1.0, min(1.0, my)), jump

    def clear(self) -> None:
        self._held.clear()


# --- recording settings --------------------------------------------------------------------------

_LOOPBACK_HOSTS = {"127.0.0.1", "localhost", "::1"}


def check_record_path(path: str) -> str | None:
    """Why ``record.path`` cannot be written, or None (nothing is created here)."""
    p = os.path.abspath(os.path.expanduser(path))
    if os.path.isdir(p):
        return f"record.path {path!r} is a directory"
    parent = os.path.dirname(p) or "."
    if not os.path.isdir(parent):
        return f"record.path {path!r}: folder {parent} does not exist"
    if os.path.exists(p) and not os.access(p, os.W_OK):
        return f"record.path {path!r} is not writable"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"record.path {path!r}: folder {parent} is not writable"
    return None


def check_live_spec(spec: str) -> str | None:
    """Why ``record.live`` is unusable, or None: 'serve' or a rerun+http URL on the loopback."""
    if spec == "serve" or re.fullmatch(r"serve:\d{1,5}", spec):
        return None
    url = urlparse(spec)
    if url.scheme not in ("rerun+http", "rerun+https", "rerun"):
        return f"record.live {spec!r}: expected 'serve', 'serve:PORT' or rerun+http://127.0.0.1:PORT/proxy"
    if (url.hostname or "") not in _LOOPBACK_HOSTS:
        return f"record.live {spec!r}: only viewers on this machine (127.0.0.1) are allowed"
    return None


def resolve_level(name: str) -> Level:
    """Load ``level`` (a path or a name in the package's levels/); ValueError with the reason."""
    from rope_sim.paths import find_level

    try:
        path = find_level(name)
    except (FileNotFoundError, OSError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    try:
        return load_level(path)
    except LevelError as exc:
        raise ValueError(f"level {name!r} does not load: {exc}") from None


@dataclass
class StepReport:
    ok: bool
    message: str


# --- the core ------------------------------------------------------------------------------------

def _warm_ropes() -> None:
    from rope_sim.core.ropes import warm_up
    from rope_sim.core.ropes.warm import KINDS

    warm_up(*KINDS, explicit=True)  # (a user may switch rope.spring_method while it runs)


class SimCore:
    """One World, stepped in real time, shared by the /world and /rope nodes.

    ``values`` holds every table parameter in effect (both nodes, both scopes). Listeners:
    ``on_state(events)`` after a step or a state change while paused (publish state and events);
    ``on_level()`` after the level (and World object) was replaced; ``on_timing()`` when the step
    rate changed (the timer then follows ``tick_rate()``).
    """

    def __init__(self, level: Level, values: Mapping[str, Any], log=None,
                 wall: Callable[[], float] = time.monotonic):
        self.log = log or _NullLog()
        self.wall = wall
        full = P.defaults()
        full.update(values)
        P.check_cross(full)
        self.ros = {k: full[k] for k in full if P.SPECS[k].scope == "ros"}
        self.level = level
        self.world = World(level, {k: full[k] for k in full if P.SPECS[k].scope == "core"})
        # compile or load every rope type's kernels now, off the step's path, so the first rope
        # fired does not stall the loop (core/ropes/warm.py)
        threading.Thread(target=_warm_ropes, name="rope-kernels-warm-up", daemon=True).start()
        self.watchdog = InputWatchdog(self.ros["input.timeout"])
        self.paused = False
        self.on_state: list[Callable[[list], None]] = []
        self.on_level: list[Callable[[], None]] = []
        self.on_timing: list[Callable[[], None]] = []
        self.observer = None
        self._debt = 0.0
        self._last_wall: float | None = None
        self._joy_buttons = (False, False)  # fire, release: for rising edges
        self._pending_observer_events: list = []
        self._extra_events: list = []  # events of the sim itself (level_loaded), not the World's
        self.skipped_steps = 0
        self._step_times: deque = deque(maxlen=STATS_WINDOW)
        self._stats_mark = (self.wall(), self.world.t)

    # --- timing -------------------------------------------------------------------------------
    def step_rate(self) -> float:
        """Fixed steps per wall second wanted: physics.rate x sim.real_time_factor."""
        return float(self.world.params["physics.rate"]) * float(self.ros["sim.real_time_factor"])

    def tick_rate(self) -> float:
        """Hz of the wall-clock timer that drives :meth:`tick` (the step rate, at most MAX_TIMER_HZ)."""
        return min(self.step_rate(), MAX_TIMER_HZ)

    def max_steps_per_tick(self) -> int:
        return MAX_CATCHUP_STEPS * max(1, math.ceil(self.step_rate() / MAX_TIMER_HZ))

    def steps_due(self, now: float) -> int:
        """Fixed steps to run now (updates the debt; drops a backlog beyond MAX_CATCHUP_STEPS)."""
        if self._last_wall is None:
            self._last_wall = now
            return 1
        elapsed = max(0.0, now - self._last_wall)
        self._last_wall = now
        self._debt += elapsed * self.step_rate()
        n = int(math.floor(self._debt + 0.5))
        cap = self.max_steps_per_tick()
        if n > cap:
            self.skipped_steps += n - cap
            self._debt = 0.0
            return cap
        self._debt -= n
        return max(n, 0)

    def tick(self, now: float | None = None) -> int:
        """Run the steps due at wall time ``now``; returns how many ran (0 while paused)."""
        now = self.wall() if now is None else now
        if self.paused:
            self._last_wall, self._debt = now, 0.0
            return 0
        n = self.steps_due(now)
        for _ in range(n):
            self._step(now)
        return n

    def _step(self, now: float) -> None:
        self._apply_input(now)
        t0 = time.perf_counter()
        self.world.step()
        took = time.perf_counter() - t0
        self._step_times.append(took)
        events = self._pop_events()
        self._observe(events, took)
        self._notify_state(events)

    # --- input --------------------------------------------------------------------------------
    def _apply_input(self, now: float) -> None:
        mx, my, jump = self.watchdog.held(now)
        reason = self.world.set_input(mx, my, jump)
        if reason:  # cannot happen for checked input; keep the world's last input then
            self.log.warning(f"input ignored: {reason}", throttle_duration_sec=2.0)

    def on_cmd_vel(self, x: float, y: float, z: float, now: float | None = None) -> str | None:
        """Take a /cmd_vel; returns why it was ignored, or None."""
        reason = check_twist(x, y, z)
        if reason is not None:
            return reason
        now = self.wall() if now is None else now
        self.watchdog.update("cmd_vel", x, y, float(z) > 0.5, now)
        return None

    def on_joy(self, axes: Sequence[float], buttons: Sequence[int], now: float | None = None):
        """Take a /joy; returns (reason or None, list of FireResult/release outcomes as text)."""
        got = joy_input(axes, buttons, self.ros)
        if isinstance(got, str):
            return got, []
        now = self.wall() if now is None else now
        mx, my, jump, fire, release = got
        self.watchdog.update("joy", mx, my, jump, now)
        done = []
        was_fire, was_release = self._joy_buttons
        self._joy_buttons = (fire, release)
        if fire and not was_fire:
            done.append("fire: " + self.fire(now).message())
        if release and not was_release:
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
        self._last_wall, self._debt = self.wall(), 0.0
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
        # publish them (and the changed state) now; the observer gets them with the next step.
        if self.paused:
            events = self._pop_events()
            self._pending_observer_events.extend(events)
            self._notify_state(events)

    def _pop_events(self) -> list:
        events = self._extra_events + self.world.pop_events()
        self._extra_events = []
        return events

    def _notify_state(self, events: list) -> None:
        for fn in self.on_state:
            fn(events)

    # --- parameters -----------------------------------------------------------------------------
    def current(self, node: str) -> dict[str, Any]:
        """The values in effect of the parameters ``node`` owns."""
        out = {}
        for spec in P.PARAMS:
            if spec.node == node:
                out[spec.name] = self.ros[spec.name] if spec.scope == "ros" else self.world.params[spec.name]
        return out

    def set_params(self, updates: Mapping[str, Any]) -> None:
        """Apply checked parameter updates of either node, all or nothing.

        Raises ParamError/ValueError (with the reason) and changes nothing when rejected. A
        ``level`` update loads that file and replaces the World (a reset at the same sim time).
        """
        core = {k: v for k, v in updates.items() if P.SPECS[k].scope == "core"}
        ros = {k: v for k, v in updates.items() if P.SPECS[k].scope == "ros" and k != "level"}
        for k, v in ros.items():
            P.check_value(k, v)
        level = resolve_level(updates["level"]) if "level" in updates else None
        merged = P.validate_updates(self.world.params, core)  # raises before any change
        old_rate = self.step_rate()
        if level is not None:
            self._replace_world(level, {k: v for k, v in merged.items() if P.SPECS[k].scope == "core"})
        elif core:
            self.world.set_params(core)
        self.ros.update(ros)
        if "level" in updates:
            self.ros["level"] = updates["level"]
        self.watchdog.timeout = float(self.ros["input.timeout"])
        for name in ros:
            if name.startswith("record."):
                self.log.warning(f"{name} takes effect when sim starts; restart sim to record with it")
        if self.step_rate() != old_rate:
            self._last_wall, self._debt = self.wall(), 0.0
            for fn in self.on_timing:
                fn()
        self._after_command()

    def _replace_world(self, level: Level, core_values: Mapping[str, Any]) -> None:
        old = self.world
        world = World(level, core_values)
        world.t, world.steps = old.t, old.steps  # sim time (and /clock) never jumps back
        if self.observer is not None:
            # A recording holds one level (replay rebuilds the World from its /meta): end it.
            self._call_observer("on_end", old)
            self.observer = None
            self.log.warning("the Rerun recording ended at the level change (a recording holds one "
                             "level); restart sim to record the new level")
        self.level, self.world = level, world
        self.watchdog.clear()
        self._extra_events.append({"t": world.t, "kind": "level_loaded", "level": level.path,
                                   "width": float(level.width), "height": float(level.height)})
        for fn in self.on_level:
            fn()

    # --- Rerun ---------------------------------------------------------------------------------
    def start_recording(self) -> str | None:
        """Create the Rerun observer from record.path / record.live. Returns what it records to,
        or None. Problems are logged as errors and the sim runs on without recording."""
        path, live = self.ros.get("record.path", ""), self.ros.get("record.live", "")
        if path:
            problem = check_record_path(path)
            if problem:
                self.log.error(f"not recording to a file: {problem}")
                path = ""
        if live:
            problem = check_live_spec(live)
            if problem:
                self.log.error(f"not streaming to a viewer: {problem}")
                live = ""
        if not path and not live:
            return None
        try:
            from rope_sim.adapters.rerun_log import RerunObserver  # lazily: only when enabled

            if path and live:
                obs = RerunObserver.both(path, live)
            elif path:
                obs = RerunObserver.to_file(path)
            else:
                obs = RerunObserver.live(live)
            obs.on_start(self.world)
        except Exception as exc:  # an optional observer must never stop the sim
            self.log.error(f"Rerun recording disabled: {type(exc).__name__}: {exc}")
            return None
        self.observer = obs
        return " and ".join(x for x in (path, live) if x)

    def _observe(self, events: list, step_time: float) -> None:
        if self.observer is None:
            return
        if self._pending_observer_events:
            events = self._pending_observer_events + events
            self._pending_observer_events = []
        self._call_observer("on_step", self.world, events, step_time=step_time)

    def _call_observer(self, method: str, *args, **kwargs) -> None:
        try:
            getattr(self.observer, method)(*args, **kwargs)
        except Exception as exc:
            self.log.error(f"Rerun recording stopped: {method} failed: {type(exc).__name__}: {exc}")
            self.observer = None

    def close(self) -> None:
        """End the recording (flushes the file)."""
        if self.observer is not None:
            self._call_observer("on_end", self.world)
            self.observer = None

    # --- diagnostics ----------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Step time mean/max (ms), achieved real-time factor since the last call, counts."""
        now, t = self.wall(), self.world.t
        w0, t0 = self._stats_mark
        self._stats_mark = (now, t)
        times = list(self._step_times)
        self._step_times.clear()
        counts = self.world.counts()
        rope = self.world.rope
        return {
            "sim_time_s": float(t),
            "steps": int(self.world.steps),
            "step_time_mean_ms": 1e3 * sum(times) / len(times) if times else 0.0,
            "step_time_max_ms": 1e3 * max(times) if times else 0.0,
            "rtf": (t - t0) / (now - w0) if now > w0 else 0.0,
            "rtf_target": float(self.ros["sim.real_time_factor"]),
            "physics_rate_hz": int(self.world.params["physics.rate"]),
            "skipped_steps": int(self.skipped_steps),
            "bodies": int(counts["bodies"]),
            "shapes": int(counts["shapes"]),
            "constraints": int(counts["constraints"]),
            "rope": rope.kind if rope is not None else "none",
            "next_rope_type": str(self.world.params["rope.type"]),
            "paused": bool(self.paused),
            "level": str(self.ros["level"]),
            "recording": self.observer is not None,
        }
