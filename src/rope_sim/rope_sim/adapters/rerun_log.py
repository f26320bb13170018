"""Rerun logging of a running World: an Observer (core/scenario.py) that writes a recording.

``RerunObserver(recording_stream)`` logs what a World does, step by step, to any Rerun sinks:

- ``RerunObserver.to_file(path)``: an .rrd file (raises :class:`RecordingError`, an OSError, at
  construction when the file cannot be written);
- ``RerunObserver.live(spec)``: ``'serve'`` (or ``'serve:PORT'``) hosts a gRPC server on
  127.0.0.1 that viewers connect to (``rerun rerun+http://127.0.0.1:9876/proxy``);
  ``'rerun+http://127.0.0.1:PORT/proxy'`` streams to a viewer already listening on loopback;
- ``RerunObserver.both(path, spec)``: file and live at once.

Entity paths (documented in docs/rerun.md):

- ``/meta`` (static JSON): everything the replay tool needs to rebuild the World;
  ``/meta/description`` (static Markdown), ``/meta/summary`` (static JSON, written at the end);
- ``/world`` holds a static Transform3D that mirrors y about the level's mid-height, so that
  everything below it is logged in world metres (REP 103, y up) and shown upright (Rerun's 2D
  view draws +y downward). Below it: ``blocks`` (static Boxes2D) and ``blocks/fill`` (static
  image of the solid tiles), ``avatar/box`` and ``avatar/facing`` (Boxes2D, Arrows2D),
  ``rope/line`` and ``rope/points`` (LineStrips2D, Points2D; drawn in front of everything),
  ``aim`` (the blue line of the maximum rope length, shown for ``AIM_SECONDS`` after a fire)
  and ``aim/hit``;
- ``/events``: TextLog per world event, with a level (INFO, WARN, ERROR, DEBUG);
- ``/metrics/...``: Scalars time series (see ``METRICS``), sent in columns every few steps;
- ``/inputs``: the commands each step ran with (``World.last_commands`` as JSON), per step.

Timelines: ``step`` (sequence, World.steps) and ``sim_time`` (duration, World.t).

Nothing here is called when logging is off: the cost of no logging is no observer at all.
"""
from __future__ import annotations

import json
import math
import os
import time
from typing import Any, Iterable

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .live_target import parse_live_target

__all__ = [
    "APPLICATION_ID",
    "AIM_SECONDS",
    "METRICS",
    "META_FORMAT",
    "ROPE_COLORS",
    "DRAW_ORDER",
    "RecordingError",
    "RerunObserver",
    "default_blueprint",
    "parse_live_spec",
]

APPLICATION_ID = "rope_sim"
META_FORMAT = "rope_sim.recording/1"
AIM_SECONDS = 0.3  # how long the aim line stays visible after a fire (as in the seed)

# Colours (RGBA). The 2D view's background is light, as in the prototype: black blocks.
BACKGROUND = (236, 236, 232)
BLOCK_COLOR = (28, 28, 30, 255)
BLOCK_FILL = (40, 40, 44, 255)
AVATAR_COLOR = (214, 0, 150, 255)  # magenta: never used by a rope
FACING_COLOR = (255, 160, 0, 255)
AIM_COLOR = (30, 90, 255, 255)  # the prototype's blue aim line
ORIGINAL_COLOR = (110, 110, 110, 110)  # what-if replays: the recorded run, faint
ROPE_COLORS = {
    "spring": (230, 60, 20, 255),  # red-orange
    "rigid": (0, 150, 70, 255),  # green
    "straight": (120, 40, 210, 255),  # violet
}
# Higher is drawn on top. The rope is drawn in front of everything (seed, ch. 2).
DRAW_ORDER = {
    "blocks/fill": 0.0,
    "blocks": 10.0,
    "original": 15.0,
    "avatar/box": 20.0,
    "avatar/facing": 21.0,
    "aim": 25.0,
    "rope/line": 30.0,
    "rope/points": 31.0,
}

# Time series: entity under /metrics -> (legend name, colour).
METRICS = {
    "avatar/speed": ("avatar speed (m/s)", (214, 0, 150)),
    "avatar/position/x": ("avatar x (m)", (120, 120, 255)),
    "avatar/position/y": ("avatar y (m)", (80, 200, 255)),
    "energy": ("total energy (J)", (230, 170, 0)),
    "rope/length": ("rope length (m)", (230, 60, 20)),
    "rope/rest_length": ("rope rest length (m)", (150, 150, 150)),
    "rope/stretch": ("stretch (length/rest - 1)", (0, 150, 70)),
    "rope/tension": ("tension (N)", (120, 40, 210)),
    "perf/step_time": ("step wall time (s)", (60, 60, 200)),
    "perf/log_time": ("logging wall time (s)", (200, 60, 60)),
    "perf/real_time_factor": ("real-time factor", (0, 140, 140)),
}

EVENT_LEVELS = {
    "rope_attached": rr.TextLogLevel.INFO,
    "rope_rejected": rr.TextLogLevel.WARN,
    "rope_released": rr.TextLogLevel.INFO,
    "wrap": rr.TextLogLevel.DEBUG,
    "unwrap": rr.TextLogLevel.DEBUG,
    "param_changed": rr.TextLogLevel.INFO,
    "rope_snapped": rr.TextLogLevel.WARN,
    "rope_fault": rr.TextLogLevel.ERROR,
    "avatar_fault": rr.TextLogLevel.ERROR,
    "reset": rr.TextLogLevel.INFO,
}


class RecordingError(OSError):
    """A recording could not be opened (unwritable file, bad live spec target)."""


# --- sinks -------------------------------------------------------------------------------------
def parse_live_spec(spec: str):
    """The Rerun sink for ``record.live`` (see :mod:`rope_sim.adapters.live_target` for what is
    accepted): only loopback is ever bound or targeted. Raises ValueError for anything else."""
    target = parse_live_target(spec)
    if target.serve_port is not None:
        return rr.GrpcServerSink(bind_ip="127.0.0.1", port=target.serve_port)
    return rr.GrpcSink(target.url)


def _file_sink(path: str | os.PathLike[str]):
    path = os.fspath(path)
    # Rerun reports an unwritable path as a RuntimeError from deep inside; check first, clearly.
    if os.path.isdir(path):
        raise RecordingError(21, f"cannot record to {path}: it is a directory", path)
    try:
        with open(path, "ab"):
            pass
    except OSError as e:
        raise RecordingError(e.errno, f"cannot record to {path}: {e.strerror}", path) from None
    return rr.FileSink(path)


def _new_stream(recording_id: str | None = None, name: str | None = None) -> rr.RecordingStream:
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    # Deterministic content: no wall-clock timeline and no tick timeline, only step and sim_time.
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


# --- blueprint ---------------------------------------------------------------------------------
def default_blueprint(width: float, height: float) -> rrb.Blueprint:
    """The world framed to the level, time series and the event log beside it."""
    world = rrb.Spatial2DView(
        name="world", origin="/", contents=["/world/**"],
        visual_bounds=rrb.VisualBounds2D(x_range=[0.0, float(width)], y_range=[0.0, float(height)]),
        background=BACKGROUND[:3],
    )
    side = rrb.Vertical(
        rrb.TimeSeriesView(name="motion", origin="/metrics",
                           contents=["/metrics/avatar/speed", "/metrics/rope/length", "/metrics/rope/rest_length"]),
        rrb.TimeSeriesView(name="rope tension", origin="/metrics", contents=["/metrics/rope/tension"]),
        rrb.Tabs(
            rrb.TimeSeriesView(name="energy", origin="/metrics", contents=["/metrics/energy"]),
            rrb.TimeSeriesView(name="stretch", origin="/metrics", contents=["/metrics/rope/stretch"]),
            rrb.TimeSeriesView(name="step cost", origin="/metrics",
                               contents=["/metrics/perf/step_time", "/metrics/perf/log_time"]),
            rrb.TimeSeriesView(name="real-time factor", origin="/metrics",
                               contents=["/metrics/perf/real_time_factor"]),
            rrb.TimeSeriesView(name="what-if", origin="/metrics", contents=["/metrics/whatif/**"]),
        ),
        rrb.TextLogView(name="events", origin="/events"),
        row_shares=[1, 1, 1, 1.2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(world, side, column_shares=[3, 2]),
        # The left panel lists the recordings of a file (the demo holds three): keep it open.
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


# --- the observer --------------------------------------------------------------------------------
def _event_text(ev: dict) -> str:
    kind = ev.get("kind", "?")
    rest = {k: v for k, v in ev.items() if k not in ("kind", "t")}

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return str(v)

    return kind + (": " + ", ".join(f"{k}={fmt(v)}" for k, v in rest.items()) if rest else "")


class _Rows:
    """Buffered rows of one entity: step, sim_time and a value per row (one row per step)."""

    __slots__ = ("steps", "times", "values")

    def __init__(self):
        self.steps: list[int] = []
        self.times: list[float] = []
        self.values: list = []

    def append(self, step: int, t: float, value) -> None:
        if self.steps and self.steps[-1] == step:  # called twice for one step: the last call wins
            self.values[-1] = value
            return
        self.steps.append(step)
        self.times.append(t)
        self.values.append(value)

    def clear(self) -> None:
        self.steps.clear()
        self.times.clear()
        self.values.clear()


FLUSH_TIMEOUT = 2.0  # s
FILE_BATCH_STEPS = 600  # a file has no viewer waiting: fewer, longer columns cost less a step


class RerunObserver:
    """Logs a World to a Rerun recording stream (see the module docstring for what and where).

    ``batch_steps``: scalar time series and inputs are buffered and sent with
    ``send_columns`` every this many steps (and at the end); 1 sends every step.
    ``color_by_tension``: brighten the rope towards white with its tension.
    ``show_original``: a replay's recorded run, drawn faintly (set by the replay tool).
    """

    def __init__(self, recording: rr.RecordingStream, *, batch_steps: int = 120,
                 color_by_tension: bool = False, extra_meta: dict | None = None,
                 close_on_end: bool = True, measure_time: bool = True):
        self.rec = recording
        self.batch_steps = max(1, int(batch_steps))
        self.color_by_tension = color_by_tension
        self.extra_meta = dict(extra_meta or {})
        self.close_on_end = close_on_end
        self.measure_time = measure_time
        self._buf: dict[str, _Rows] = {}
        self._last_cmd: tuple = (None, "")  # the last step's commands and their JSON
        self._index_cache: dict[tuple, list] = {}  # one flush's time columns by their rows' times
        self._inputs = _Rows()
        self._avatar = _Rows()
        self._rope = _Rows()
        self._now = (0, 0.0)
        self._time_set = False
        self._pending = 0
        self._rope_logged = False
        self._fire_seen = None
        self._aim_until = None
        self._last_step = None
        self._t_prev_end = None
        self._t_prev_start = None
        self._started = False
        self._closed = False
        self.step_seconds = 0.0  # totals, for the caller's report
        self.log_seconds = 0.0
        self.steps_logged = 0

    # --- constructors ---------------------------------------------------------------
    @classmethod
    def to_file(cls, path, *, recording_id: str | None = None, name: str | None = None, **kw) -> "RerunObserver":
        sink = _file_sink(path)
        rec = _new_stream(recording_id)
        rec.set_sinks(sink)
        kw.setdefault("batch_steps", FILE_BATCH_STEPS)
        ob = cls(rec, **kw)
        ob.name = name
        return ob

    @classmethod
    def live(cls, spec: str, *, recording_id: str | None = None, name: str | None = None, **kw) -> "RerunObserver":
        sink = parse_live_spec(spec)
        rec = _new_stream(recording_id)
        rec.set_sinks(sink)
        kw.setdefault("batch_steps", 6)  # a tenth of a second behind at 60 Hz
        ob = cls(rec, **kw)
        ob.name = name
        ob.uri = getattr(sink, "uri", spec)
        return ob

    @classmethod
    def both(cls, path, spec: str, *, recording_id: str | None = None, name: str | None = None,
             **kw) -> "RerunObserver":
        fsink = _file_sink(path)
        lsink = parse_live_spec(spec)
        rec = _new_stream(recording_id)
        rec.set_sinks(fsink, lsink)
        kw.setdefault("batch_steps", 6)
        ob = cls(rec, **kw)
        ob.name = name
        ob.uri = getattr(lsink, "uri", spec)
        return ob

    name: str | None = None
    uri: str | None = None

    # --- Observer protocol --------------------------------------------------------------
    def on_start(self, world, scenario=None) -> None:
        t0 = time.perf_counter()
        rec = self.rec
        level = world.level
        if self.name:
            rec.send_recording_name(self.name)
        elif scenario is not None and getattr(scenario, "path", None):
            rec.send_recording_name(os.path.splitext(os.path.basename(scenario.path))[0])
        rec.send_blueprint(default_blueprint(level.width, level.height), make_active=True, make_default=True)
        meta = {
            "format": META_FORMAT,
            "level": os.path.abspath(level.path) if level.path else "",
            "level_size": [float(level.width), float(level.height)],
            "params": dict(world.params),
            "avatar_start": [float(v) for v in world.spawn],
            "rope_at_start": (list(map(float, scenario.rope_anchor))
                              if scenario is not None and scenario.rope_anchor is not None else None),
            "physics_rate": world.params["physics.rate"],
            "start_step": int(world.steps),
            "start_t": float(world.t),
            "start_state": world.avatar.state().as_dict(),
            "scenario": os.path.abspath(scenario.path) if scenario is not None and scenario.path else None,
            **self.extra_meta,
        }
        rec.log("/meta", rr.TextDocument(json.dumps(meta, indent=1), media_type="text/plain"), static=True)
        if scenario is not None and getattr(scenario, "description", ""):
            rec.log("/meta/description", rr.TextDocument(scenario.description, media_type=rr.MediaType.MARKDOWN),
                    static=True)
        # y up -> y down: display y = H - world y, so the level is upright and inside [0, W] x [0, H].
        rec.log("/world", rr.Transform3D(translation=[0.0, float(level.height), 0.0], scale=[1.0, -1.0, 1.0]),
                static=True)
        blocks = list(level.blocks)
        if blocks:
            mins = np.array([[b.x0, b.y0] for b in blocks], dtype=np.float32)
            sizes = np.array([[b.x1 - b.x0, b.y1 - b.y0] for b in blocks], dtype=np.float32)
            rec.log("/world/blocks", rr.Boxes2D(mins=mins, sizes=sizes, colors=BLOCK_COLOR, radii=0.03,
                                                draw_order=DRAW_ORDER["blocks"]), static=True)
        self._log_fill(level)
        for path, (name, color) in METRICS.items():
            rec.log(f"/metrics/{path}", rr.SeriesLines(names=name, colors=color, widths=1.5), static=True)
        self._started = True
        self._t_prev_end = time.perf_counter()
        self.log_seconds += self._t_prev_end - t0

    def _log_fill(self, level) -> None:
        solid = getattr(level, "solid", None)
        ts = float(getattr(level, "tile_size", 0.0) or 0.0)
        if solid is None or ts <= 0 or solid.size == 0:
            return
        grid = np.asarray(solid, dtype=bool)
        # Opaque: the viewer draws transparent image pixels black, so empty tiles get the background.
        rgba = np.empty(grid.shape + (4,), dtype=np.uint8)
        rgba[...] = BACKGROUND[:3] + (255,)
        rgba[grid] = BLOCK_FILL
        # Row 0 of the grid is the bottom row; under /world (y up) image row v spans y in [v, v+1].
        self.rec.log("/world/blocks/fill", rr.Transform3D(scale=[ts, ts, 1.0]), static=True)
        self.rec.log("/world/blocks/fill", rr.Image(rgba, color_model="RGBA", draw_order=DRAW_ORDER["blocks/fill"]),
                     static=True)

    def on_step(self, world, events: Iterable[dict] = (), step_time: float | None = None) -> None:
        t_start = time.perf_counter()
        if not self._started:
            self.on_start(world, None)
            t_start = time.perf_counter()
        if step_time is None and self.measure_time and self._t_prev_end is not None:
            step_time = t_start - self._t_prev_end
        step, t = int(world.steps), float(world.t)
        self._now = (step, t)
        self._time_set = False
        # Events and other rare things are logged at once; per-step data is buffered in columns.
        for ev in events:
            kind = ev.get("kind", "")
            self._log_now("/events", rr.TextLog(_event_text(ev), level=EVENT_LEVELS.get(kind, rr.TextLogLevel.INFO)))
        av = world.avatar
        st = av.state()
        half = 0.5 * float(av.size)
        self._avatar.append(step, t, (st.x, st.y, half, 0.45 * st.facing))
        rope = world.rope
        if rope is not None:
            self._push_rope(world, rope, step, t)
        elif self._rope_logged:
            self._flush_spatial()  # the clear must not precede buffered rope rows of this step
            self._log_now("/world/rope", rr.Clear(recursive=True))
            self._rope_logged = False
        self._log_aim(world, t)
        if step > 0 and (self._last_step is None or step > self._last_step):
            cmd = world.last_commands
            if cmd.get("actions") or cmd != self._last_cmd[0]:  # mostly the same input held: its text once
                self._last_cmd = (cmd, json.dumps(cmd, separators=(",", ":")))
            self._inputs.append(step, t, self._last_cmd[1])
        push = self._push
        push("avatar/speed", step, t, math.hypot(st.vx, st.vy))
        push("avatar/position/x", step, t, st.x)
        push("avatar/position/y", step, t, st.y)
        push("energy", step, t, world.energy())
        if rope is not None:
            length, rest = float(rope.length), float(rope.rest_length)
            push("rope/length", step, t, length)
            push("rope/rest_length", step, t, rest)
            push("rope/stretch", step, t, length / rest - 1.0 if rest > 0 else float("nan"))
            push("rope/tension", step, t, float(rope.tension))
        if step_time is not None and step > 0:
            push("perf/step_time", step, t, float(step_time))
            if self._t_prev_start is not None:
                cycle = t_start - self._t_prev_start  # step + runner + the last step's logging
                if cycle > 0:
                    push("perf/real_time_factor", step, t, world.dt / cycle)
            self.step_seconds += float(step_time)
        self._last_step = step
        self._pending += 1
        if self._pending >= self.batch_steps:
            self.flush_columns()
        t_end = time.perf_counter()
        if step > 0:
            push("perf/log_time", step, t, t_end - t_start)
        self.log_seconds += t_end - t_start
        self.steps_logged += 1
        self._t_prev_start = t_start
        self._t_prev_end = t_end

    def _log_now(self, path: str, archetype) -> None:
        if not self._time_set:
            step, t = self._now
            self.rec.set_time("step", sequence=step)
            self.rec.set_time("sim_time", duration=t)
            self._time_set = True
        self.rec.log(path, archetype)

    def _push_rope(self, world, rope, step: int, t: float) -> None:
        pts = np.asarray(rope.points(), dtype=np.float32)
        color = ROPE_COLORS.get(rope.kind, (0, 0, 0, 255))
        if self.color_by_tension:
            ref = 4.0 * world.avatar.mass * max(world.params["gravity"], 1e-3)
            k = min(1.0, max(0.0, float(rope.tension) / ref))
            color = tuple(int(c + (255 - c) * 0.7 * k) for c in color[:3]) + (255,)
        radius = float(getattr(rope, "radius", 0.04) or 0.04)
        if rope.kind == "rigid":  # the balls are the rope (seed, ch. 3)
            line_r, point_r = max(0.02, 0.5 * radius), radius
        elif rope.kind == "straight":  # corners and ends
            line_r, point_r = 0.05, 0.08
        else:
            line_r, point_r = 0.05, radius
        self._rope.append(step, t, (pts, color, line_r, point_r))
        self._rope_logged = True

    def _log_aim(self, world, t: float) -> None:
        fire = world.last_fire
        if fire is not None and fire is not self._fire_seen:
            self._fire_seen = fire
            start, end = fire["start"], fire["end"]
            self._log_now("/world/aim", rr.LineStrips2D([[start, end]], colors=AIM_COLOR, radii=0.05,
                                                        draw_order=DRAW_ORDER["aim"]))
            if fire.get("hit") is not None:
                self._log_now("/world/aim/hit", rr.Points2D([fire["hit"]], colors=AIM_COLOR, radii=0.15,
                                                            draw_order=DRAW_ORDER["aim"]))
            self._aim_until = float(fire["t"]) + AIM_SECONDS
        elif self._aim_until is not None and t >= self._aim_until - 1e-9:
            self._log_now("/world/aim", rr.Clear(recursive=True))
            self._aim_until = None

    def push_metric(self, name: str, step: int, t: float, value: float) -> None:
        """Buffer one value of the time series /metrics/<name> (sent with the others)."""
        self._push(name, step, t, float(value))

    def _push(self, name: str, step: int, t: float, value: float) -> None:
        buf = self._buf.get(name)
        if buf is None:
            buf = self._buf[name] = _Rows()
        buf.append(step, t, value)

    def _indexes(self, rows: "_Rows"):
        # The series of one flush mostly share their steps: their time columns are built once.
        # Nanoseconds rounded as rr.set_time rounds a float (Rerun's list path, element by element).
        key = (tuple(rows.steps), tuple(rows.times))
        cols = self._index_cache.get(key)
        if cols is None:
            nanos = np.round(np.asarray(rows.times, dtype=np.float64) * 1e9).astype(np.int64)
            cols = self._index_cache[key] = [rr.TimeColumn("step", sequence=np.asarray(rows.steps, dtype=np.int64)),
                                             rr.TimeColumn("sim_time", duration=nanos.astype("timedelta64[ns]"))]
        return cols

    def _flush_spatial(self) -> None:
        rec = self.rec
        av = self._avatar
        if av.steps:
            a = np.asarray(av.values, dtype=np.float32)
            n = len(a)
            idx = self._indexes(av)
            rec.send_columns("/world/avatar/box", indexes=idx, columns=rr.Boxes2D.columns(
                centers=a[:, 0:2], half_sizes=np.repeat(a[:, 2:3], 2, axis=1),
                colors=np.tile(np.array(AVATAR_COLOR, dtype=np.uint8), (n, 1)), radii=np.full(n, 0.06, np.float32),
                draw_order=np.full(n, DRAW_ORDER["avatar/box"], np.float32)))
            vec = np.zeros((n, 2), dtype=np.float32)
            vec[:, 0] = a[:, 3]
            rec.send_columns("/world/avatar/facing", indexes=idx, columns=rr.Arrows2D.columns(
                origins=a[:, 0:2], vectors=vec,
                colors=np.tile(np.array(FACING_COLOR, dtype=np.uint8), (n, 1)), radii=np.full(n, 0.05, np.float32),
                draw_order=np.full(n, DRAW_ORDER["avatar/facing"], np.float32)))
            av.clear()
        rp = self._rope
        if rp.steps:
            pts = [v[0] for v in rp.values]
            n = len(pts)
            colors = np.array([v[1] for v in rp.values], dtype=np.uint8)
            line_r = np.array([v[2] for v in rp.values], dtype=np.float32)
            point_r = np.array([v[3] for v in rp.values], dtype=np.float32)
            idx = self._indexes(rp)
            rec.send_columns("/world/rope/line", indexes=idx, columns=rr.LineStrips2D.columns(
                strips=pts, colors=colors, radii=line_r,
                draw_order=np.full(n, DRAW_ORDER["rope/line"], np.float32)))
            lengths = [len(p) for p in pts]
            rec.send_columns("/world/rope/points", indexes=idx, columns=[
                *rr.Points2D.columns(positions=np.concatenate(pts)).partition(lengths),
                *rr.Points2D.columns(colors=colors, radii=point_r,
                                     draw_order=np.full(n, DRAW_ORDER["rope/points"], np.float32))])
            rp.clear()

    def flush_columns(self) -> None:
        """Send the buffered rows (spatial state, time series, inputs) now."""
        rec = self.rec
        self._flush_spatial()
        for name, rows in self._buf.items():
            if not rows.steps:
                continue
            rec.send_columns(f"/metrics/{name}", indexes=self._indexes(rows),
                             columns=rr.Scalars.columns(scalars=np.asarray(rows.values, dtype=np.float64)))
            rows.clear()
        rows = self._inputs
        if rows.steps:
            rec.send_columns("/inputs", indexes=self._indexes(rows), columns=rr.TextDocument.columns(text=rows.values))
            rows.clear()
        self._index_cache.clear()
        self._pending = 0

    def on_end(self, world) -> None:
        if self._closed:
            return
        self.flush_columns()
        summary = {"steps": int(world.steps), "sim_seconds": float(world.t),
                   "steps_logged": self.steps_logged,
                   "step_wall_seconds": self.step_seconds, "log_wall_seconds": self.log_seconds,
                   "counts": world.counts()}
        self.rec.log("/meta/summary", rr.TextDocument(json.dumps(summary, indent=1), media_type="text/plain"),
                     static=True)
        if self.close_on_end:
            self.close()

    def close(self) -> None:
        """Flush and close the sinks (the file gets its footer). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self.flush_columns()
        except Exception:  # noqa: BLE001 - closing must not fail on a half-broken stream
            pass
        # bounded: a live viewer that went away must not hold up the shutdown
        self.rec.flush(timeout_sec=FLUSH_TIMEOUT)
        self.rec.disconnect()
