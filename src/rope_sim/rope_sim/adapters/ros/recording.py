"""The optional Rerun recording of the ``sim`` node (no rclpy).

:class:`Recording` wraps the :class:`~rope_sim.adapters.rerun_log.RerunObserver` made from
``record.path`` / ``record.live``: it is created at start only, never stops the sim (a failing
call logs an error and ends the recording), carries events that happened while paused over to
the next recorded step, and ends at a level change (a recording holds one level).
"""
from __future__ import annotations

from typing import Any, Mapping

from .sim_core import check_live_spec, check_record_path

__all__ = ["Recording"]


class Recording:
    def __init__(self, log):
        self.log = log
        self.observer = None
        self._pending_events: list = []

    @property
    def active(self) -> bool:
        return self.observer is not None

    def start(self, settings: Mapping[str, Any], world) -> str | None:
        """Create the observer from record.path / record.live. Returns what it records to, or
        None. Problems are logged as errors and the sim runs on without recording."""
        path, live = settings.get("record.path", ""), settings.get("record.live", "")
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
            obs.on_start(world)
        except Exception as exc:  # an optional observer must never stop the sim
            self.log.error(f"Rerun recording disabled: {type(exc).__name__}: {exc}")
            return None
        self.observer = obs
        return " and ".join(x for x in (path, live) if x)

    def hold_events(self, events: list) -> None:
        """Events published while paused: recorded with the next step."""
        if self.observer is not None:
            self._pending_events.extend(events)

    def step(self, world, events: list, step_time: float) -> None:
        if self.observer is None:
            return
        if self._pending_events:
            events = self._pending_events + events
            self._pending_events = []
        self._call("on_step", world, events, step_time=step_time)

    def level_changed(self, old_world) -> None:
        if self.observer is None:
            return
        # A recording holds one level (replay rebuilds the World from its /meta): end it.
        self._call("on_end", old_world)
        self.observer = None
        self.log.warning("the Rerun recording ended at the level change (a recording holds one "
                         "level); restart sim to record the new level")

    def close(self, world) -> None:
        """End the recording (flushes the file)."""
        if self.observer is not None:
            self._call("on_end", world)
            self.observer = None

    def _call(self, method: str, *args, **kwargs) -> None:
        try:
            getattr(self.observer, method)(*args, **kwargs)
        except Exception as exc:
            self.log.error(f"Rerun recording stopped: {method} failed: {type(exc).__name__}: {exc}")
            self.observer = None
