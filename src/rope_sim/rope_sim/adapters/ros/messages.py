"""Pure conversions from the world's state to ROS messages (no node, no publishing).

Frames and units (REP 103): one fixed frame ``world`` (x right, y up, z out of the screen, metres,
origin at the bottom-left corner of the level); the avatar's frame is ``avatar``. Every stamp is
simulated time (the time published on /clock).
"""
from __future__ import annotations

import json
import math
from typing import Any, Iterable, Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry, Path
from rosgraph_msgs.msg import Clock
from std_msgs.msg import ColorRGBA, Float64, Header, String
from visualization_msgs.msg import Marker, MarkerArray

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

FRAME_ID = "world"
AVATAR_FRAME_ID = "avatar"
AIM_SHOW_S = 0.3  # s of sim time the aim line stays after a fire (the prototype's blue line)
MARKER_Z = 0.0
ROPE_WIDTH = 0.05  # m, line width of the rope marker
AIM_WIDTH = 0.03

_GREY = ColorRGBA(r=0.15, g=0.15, b=0.15, a=1.0)
_AVATAR = ColorRGBA(r=0.95, g=0.55, b=0.1, a=1.0)
_FACING = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
_ROPE = {"spring": ColorRGBA(r=0.85, g=0.2, b=0.2, a=1.0),
         "rigid": ColorRGBA(r=0.2, g=0.7, b=0.25, a=1.0),
         "straight": ColorRGBA(r=0.8, g=0.2, b=0.8, a=1.0)}
_BLUE = ColorRGBA(r=0.2, g=0.4, b=1.0, a=0.9)


def time_msg(t: float) -> Time:
    """A builtin_interfaces/Time for ``t`` seconds (t >= 0, rounded to the nanosecond)."""
    ns = int(round(max(0.0, float(t)) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def clock_msg(t: float) -> Clock:
    return Clock(clock=time_msg(t))


def header(t: float, frame_id: str = FRAME_ID) -> Header:
    return Header(stamp=time_msg(t), frame_id=frame_id)


def _point(x: float, y: float) -> Point:
    return Point(x=float(x), y=float(y), z=MARKER_Z)


def odometry_msg(world, t: float) -> Odometry:
    """The avatar's pose and velocity. Orientation is the identity (the avatar box never rotates;
    its facing is the /markers arrow), so the twist, given in the child frame, has the world's axes."""
    b = world.avatar.body
    msg = Odometry(header=header(t), child_frame_id=AVATAR_FRAME_ID)
    msg.pose.pose.position = _point(b.position.x, b.position.y)
    msg.pose.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    msg.twist.twist.linear.x = float(b.velocity.x)
    msg.twist.twist.linear.y = float(b.velocity.y)
    return msg


def _rope_points(world) -> np.ndarray:
    if world.rope is None:
        return np.zeros((0, 2))
    return np.asarray(world.rope.points(), dtype=float).reshape(-1, 2)


def rope_path_msg(world, t: float) -> Path:
    """The rope's points from the anchor to the avatar; no poses when there is no rope."""
    h = header(t)
    msg = Path(header=h)
    for x, y in _rope_points(world):
        ps = PoseStamped(header=h)
        ps.pose.position = _point(x, y)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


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
    grid.data = (solid.astype(np.int8) * 100).ravel(order="C").tolist()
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


def _line(ns: str, t: float, pts: Iterable, width: float, color: ColorRGBA) -> Marker:
    m = Marker(header=header(t), ns=ns, id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    m.pose.orientation.w = 1.0
    m.scale.x = width
    m.color = color
    m.points = [Point(x=float(x), y=float(y), z=MARKER_Z + 0.01) for x, y in pts]
    return m


def _delete(ns: str, t: float) -> Marker:
    m = Marker(header=header(t), ns=ns, id=0, action=Marker.DELETE)
    m.pose.orientation.w = 1.0
    return m


def dynamic_markers_msg(world, t: float) -> MarkerArray:
    """Avatar CUBE, facing ARROW, rope LINE_STRIP and (for AIM_SHOW_S after a fire) the blue aim
    line from the avatar to max_length along the aim; absent items are sent as DELETE."""
    b = world.avatar.body
    x, y = float(b.position.x), float(b.position.y)
    size = float(world.avatar.size)
    out = []
    cube = Marker(header=header(t), ns="avatar", id=0, type=Marker.CUBE, action=Marker.ADD)
    cube.pose.position = _point(x, y)
    cube.pose.orientation.w = 1.0
    cube.scale.x = cube.scale.y = cube.scale.z = size
    cube.color = _AVATAR
    out.append(cube)
    arrow = Marker(header=header(t), ns="facing", id=0, type=Marker.ARROW, action=Marker.ADD)
    arrow.pose.orientation.w = 1.0
    facing = float(world.avatar.facing)
    arrow.points = [_point(x, y), _point(x + facing * 0.8 * size, y)]
    arrow.points[0].z = arrow.points[1].z = MARKER_Z + size  # in front of the cube
    arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.06, 0.14, 0.14  # shaft, head diameter, head length
    arrow.color = _FACING
    out.append(arrow)
    pts = _rope_points(world)
    if len(pts) >= 2:
        out.append(_line("rope", t, pts, ROPE_WIDTH, _ROPE.get(world.rope.kind, _ROPE["spring"])))
    else:
        out.append(_delete("rope", t))
    fire = world.last_fire
    if fire is not None and 0.0 <= world.t - fire["t"] <= AIM_SHOW_S:
        end = fire["hit"] if fire.get("hit") is not None else fire["end"]
        out.append(_line("aim", t, (fire["start"], end), AIM_WIDTH, _BLUE))
    else:
        out.append(_delete("aim", t))
    return MarkerArray(markers=out)


def diagnostics_msg(stats: Mapping[str, Any], t: float, target_rtf: float) -> DiagnosticArray:
    """One DiagnosticStatus ``rope_sim: physics`` with the stats as key/values; WARN when the
    achieved real-time factor is under 90 % of the target while running, ERROR after a fault."""
    status = DiagnosticStatus(name="rope_sim: physics", hardware_id="rope_sim")
    rtf = stats.get("rtf")
    if stats.get("paused"):
        status.level, status.message = DiagnosticStatus.OK, "paused"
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
