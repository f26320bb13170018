"""Pure conversions from the world's state to ROS messages (no node, no publishing).

Frames and units (REP 103): one fixed frame ``world`` (x right, y up, z out of the screen, metres,
origin at the bottom-left corner of the level); the avatar's frame is ``avatar``. Every stamp is
simulated time (the time published on /clock).
"""
from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry, Path
from rosgraph_msgs.msg import Clock
from std_msgs.msg import ColorRGBA, Float64, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from .state_msgs import (AIM_SHOW_S, AVATAR_FRAME_ID, FRAME_ID, MARKER_Z, DynamicMarkersBuilder,
                         OdometryBuilder, RopePathBuilder)

__all__ = [
    "FRAME_ID",
    "AVATAR_FRAME_ID",
    "AIM_SHOW_S",
    "time_msg",
    "clock_msg",
    "header",
    "odometry_msg",
    "rope_path_msg",
    "rope_scalars",
    "float_msg",
    "occupancy_grid_msg",
    "level_markers_msg",
    "dynamic_markers_msg",
    "diagnostics_msg",
    "event_json",
    "event_msg",
]

_GREY = ColorRGBA(r=0.15, g=0.15, b=0.15, a=1.0)


def time_msg(t: float) -> Time:
    """A builtin_interfaces/Time for ``t`` seconds (t >= 0, rounded to the nanosecond)."""
    ns = int(round(max(0.0, float(t)) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def clock_msg(t: float) -> Clock:
    return Clock(clock=time_msg(t))


def header(t: float, frame_id: str = FRAME_ID) -> Header:
    return Header(stamp=time_msg(t), frame_id=frame_id)


def odometry_msg(world, t: float) -> Odometry:
    """The avatar's pose and velocity (see :class:`.state_msgs.OdometryBuilder`)."""
    return OdometryBuilder().build(world, t)


def rope_path_msg(world, t: float) -> Path:
    """The rope's points from the anchor to the avatar; no poses when there is no rope."""
    return RopePathBuilder().build(world, t)


def rope_scalars(world) -> tuple[float, float, float]:
    """(length m, rest_length m, tension N): NaN, NaN, 0.0 when there is no rope."""
    r = world.rope
    if r is None:
        return math.nan, math.nan, 0.0
    return float(r.length), float(r.rest_length), float(r.tension)


def float_msg(value: float) -> Float64:
    return Float64(data=float(value))


def occupancy_grid_msg(level, t: float = 0.0) -> OccupancyGrid:
    """The level's solid tiles: 100 = solid, 0 = free; cell (0, 0) is the bottom-left tile, rows
    run bottom to top (the level's own ``solid[row, col]`` layout, and OccupancyGrid's)."""
    solid = np.asarray(level.solid, dtype=bool)
    rows, cols = solid.shape
    info = MapMetaData(map_load_time=time_msg(t), resolution=float(level.tile_size), width=int(cols),
                       height=int(rows))
    info.origin.orientation.w = 1.0
    grid = OccupancyGrid(header=header(t), info=info)
    grid.data = (solid.astype(np.int8) * 100).ravel(order="C")  # an array field takes numpy
    return grid


def level_markers_msg(level, t: float = 0.0) -> MarkerArray:
    """The solid tiles as one CUBE_LIST (namespace ``level``), one cube per tile."""
    ts = float(level.tile_size)
    m = Marker(header=header(t), ns="level", id=0, type=Marker.CUBE_LIST, action=Marker.ADD)
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = ts
    m.scale.z = ts
    m.color = _GREY
    rows, cols = np.nonzero(np.asarray(level.solid, dtype=bool))
    m.points = [Point(x=(c + 0.5) * ts, y=(r + 0.5) * ts, z=MARKER_Z - ts)
                for r, c in zip(rows.tolist(), cols.tolist())]
    return MarkerArray(markers=[m])


def dynamic_markers_msg(world, t: float) -> MarkerArray:
    """Avatar, facing arrow, rope and aim line (see :class:`.state_msgs.DynamicMarkersBuilder`)."""
    return DynamicMarkersBuilder().build(world, t)


def diagnostics_msg(stats: Mapping[str, Any], t: float, target_rtf: float) -> DiagnosticArray:
    """One DiagnosticStatus ``rope_sim: physics`` with the stats as key/values; WARN when the
    achieved real-time factor is under 90 % of the target while running paced."""
    status = DiagnosticStatus(name="rope_sim: physics", hardware_id="rope_sim")
    rtf = stats.get("rtf")
    if stats.get("paused"):
        status.level, status.message = DiagnosticStatus.OK, "paused"
    elif stats.get("unpaced"):  # no real-time target: the achieved factor is how fast it goes
        status.level = DiagnosticStatus.OK
        status.message = f"unpaced: achieved real-time factor {rtf:.2f}" if rtf is not None else "unpaced"
    elif rtf is not None and math.isfinite(rtf) and rtf < 0.9 * target_rtf:
        status.level = DiagnosticStatus.WARN
        status.message = f"behind real time: achieved real-time factor {rtf:.2f} of {target_rtf:g}"
    else:
        status.level, status.message = DiagnosticStatus.OK, "running"
    for key, value in stats.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
        elif isinstance(value, bool):
            text = "true" if value else "false"
        else:
            text = str(value)
        status.values.append(KeyValue(key=str(key), value=text))
    return DiagnosticArray(header=header(t, ""), status=[status])


def _plain(value: Any) -> Any:
    """JSON-ready copy: numpy to Python, non-finite floats to None, tuples to lists."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def event_json(event: Mapping[str, Any]) -> str:
    """A world event as one line of strict JSON (``{"t": ..., "kind": ..., ...}``)."""
    return json.dumps(_plain(event), separators=(", ", ": "), allow_nan=False)


def event_msg(event: Mapping[str, Any]) -> String:
    return String(data=event_json(event))
