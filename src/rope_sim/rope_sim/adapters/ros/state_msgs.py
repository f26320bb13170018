"""Per-step messages of the ``sim`` node, built into reused message objects.

A step publishes the same few messages; building them new each time (a PoseStamped and a Point per
rope point, a Header per marker) cost more than the step at 60 Hz. Here each message object is
made once and only its numbers change; rclpy serialises at ``publish()``, so reuse is safe. The
pure one-shot conversions in :mod:`.messages` use these builders too, so both give equal messages.
"""
from __future__ import annotations

import struct

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import ColorRGBA, Float64
from visualization_msgs.msg import Marker, MarkerArray

__all__ = ["FRAME_ID", "AVATAR_FRAME_ID", "AIM_SHOW_S", "MARKER_Z", "stamp_of", "rope_points",
           "clock_cdr", "OdometryBuilder", "FloatBuilder", "RopePathBuilder", "DynamicMarkersBuilder"]

FRAME_ID = "world"
AVATAR_FRAME_ID = "avatar"
AIM_SHOW_S = 0.3  # s of sim time the aim line stays after a fire (the prototype's blue line)
MARKER_Z = 0.0
ROPE_WIDTH = 0.05  # m, line width of the rope marker
AIM_WIDTH = 0.03

_AVATAR = ColorRGBA(r=0.95, g=0.55, b=0.1, a=1.0)
_FACING = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
_ROPE = {"spring": ColorRGBA(r=0.85, g=0.2, b=0.2, a=1.0),
         "rigid": ColorRGBA(r=0.2, g=0.7, b=0.25, a=1.0),
         "straight": ColorRGBA(r=0.8, g=0.2, b=0.8, a=1.0)}
_BLUE = ColorRGBA(r=0.2, g=0.4, b=1.0, a=0.9)


def stamp_of(t: float, out) -> None:
    """Write ``t`` seconds (t >= 0, rounded to the nanosecond) into a builtin_interfaces/Time."""
    ns = int(round(max(0.0, float(t)) * 1e9))
    out.sec, out.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def rope_points(world) -> np.ndarray:
    if world.rope is None:
        return np.zeros((0, 2))
    return np.asarray(world.rope.points(), dtype=float).reshape(-1, 2)


class _PointPool:
    """Point objects reused from one step to the next; ``take(xy, z)`` fills the first len(xy)."""

    def __init__(self) -> None:
        self._pool: list[Point] = []

    def take(self, xy, z: float) -> list[Point]:
        n = len(xy)
        while len(self._pool) < n:
            self._pool.append(Point(z=z))
        out = self._pool[:n]
        for p, (x, y) in zip(out, xy):
            p.x, p.y, p.z = x, y, z
        return out


_CLOCK_CDR = struct.Struct("<4siI")  # encapsulation header, then builtin_interfaces/Time sec, nanosec
_CDR_LE = b"\x00\x01\x00\x00"  # CDR, little endian (the numbers below are packed so)


def clock_cdr(t: float) -> bytes:
    """A rosgraph_msgs/Clock at ``t`` s, serialised as ``publish()`` would send it. It goes out
    every step someone subscribes: packing 12 bytes skips the message object's conversion."""
    sec, nanosec = divmod(round(t * 1e9) if t > 0.0 else 0, 1_000_000_000)  # as stamp_of rounds
    return _CLOCK_CDR.pack(_CDR_LE, sec, nanosec)


class FloatBuilder:
    def __init__(self) -> None:
        self.msg = Float64()

    def build(self, value: float) -> Float64:
        self.msg.data = float(value)
        return self.msg


class OdometryBuilder:
    """The avatar's pose and velocity. Orientation is the identity (the avatar box never rotates;
    its facing is the /markers arrow), so the twist, given in the child frame, has the world's axes."""

    def __init__(self) -> None:
        self.msg = Odometry(child_frame_id=AVATAR_FRAME_ID)
        self.msg.header.frame_id = FRAME_ID
        self.msg.pose.pose.orientation.w = 1.0

    def build(self, world, t: float) -> Odometry:
        b = world.avatar.body
        stamp_of(t, self.msg.header.stamp)
        pos, vel = self.msg.pose.pose.position, self.msg.twist.twist.linear
        pos.x, pos.y, pos.z = float(b.position.x), float(b.position.y), MARKER_Z
        vel.x, vel.y = float(b.velocity.x), float(b.velocity.y)
        return self.msg


class RopePathBuilder:
    """The rope's points from the anchor to the avatar; no poses when there is no rope."""

    def __init__(self) -> None:
        self.msg = Path()
        self.msg.header.frame_id = FRAME_ID
        self._poses: list[PoseStamped] = []

    def build(self, world, t: float) -> Path:
        stamp_of(t, self.msg.header.stamp)
        stamp = self.msg.header.stamp
        xy = rope_points(world).tolist()
        while len(self._poses) < len(xy):
            ps = PoseStamped()
            ps.header.frame_id = FRAME_ID
            ps.pose.orientation.w = 1.0
            self._poses.append(ps)
        poses = self._poses[:len(xy)]
        for ps, (x, y) in zip(poses, xy):
            ps.header.stamp = stamp
            p = ps.pose.position
            p.x, p.y, p.z = x, y, MARKER_Z
        self.msg.poses = poses
        return self.msg


def _marker(ns: str, kind: int, color: ColorRGBA | None = None) -> Marker:
    m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD)
    m.header.frame_id = FRAME_ID
    m.pose.orientation.w = 1.0
    if color is not None:
        m.color = color
    return m


class DynamicMarkersBuilder:
    """Avatar CUBE, facing ARROW, rope LINE_STRIP and (for AIM_SHOW_S after a fire) the blue aim
    line from the avatar to max_length along the aim; absent items are sent as DELETE."""

    def __init__(self) -> None:
        self.cube = _marker("avatar", Marker.CUBE, _AVATAR)
        self.arrow = _marker("facing", Marker.ARROW, _FACING)
        self.arrow.points = [Point(), Point()]
        self.arrow.scale.x, self.arrow.scale.y, self.arrow.scale.z = 0.06, 0.14, 0.14  # shaft, head
        self.rope = _marker("rope", Marker.LINE_STRIP)
        self.rope.scale.x = ROPE_WIDTH
        self.aim = _marker("aim", Marker.LINE_STRIP, _BLUE)
        self.aim.scale.x = AIM_WIDTH
        self._rope_pts, self._aim_pts = _PointPool(), _PointPool()
        self.msg = MarkerArray(markers=[self.cube, self.arrow, self.rope, self.aim])

    def build(self, world, t: float) -> MarkerArray:
        stamp = self.cube.header.stamp
        stamp_of(t, stamp)
        b = world.avatar.body
        x, y = float(b.position.x), float(b.position.y)
        size = float(world.avatar.size)
        cube = self.cube
        cube.pose.position.x, cube.pose.position.y = x, y
        cube.scale.x = cube.scale.y = cube.scale.z = size
        arrow = self.arrow
        arrow.header.stamp = stamp
        tail, head = arrow.points
        facing = float(world.avatar.facing)
        tail.x, tail.y, head.x, head.y = x, y, x + facing * 0.8 * size, y
        tail.z = head.z = MARKER_Z + size  # in front of the cube
        xy = rope_points(world).tolist()
        self._line(self.rope, stamp, xy if len(xy) >= 2 else None, self._rope_pts)
        if len(xy) >= 2:
            self.rope.color = _ROPE.get(world.rope.kind, _ROPE["spring"])
        fire = world.last_fire
        aim = None
        if fire is not None and 0.0 <= world.t - fire["t"] <= AIM_SHOW_S:
            end = fire["hit"] if fire.get("hit") is not None else fire["end"]
            aim = [(float(fire["start"][0]), float(fire["start"][1])), (float(end[0]), float(end[1]))]
        self._line(self.aim, stamp, aim, self._aim_pts)
        return self.msg

    @staticmethod
    def _line(m: Marker, stamp, xy, pool: _PointPool) -> None:
        m.header.stamp = stamp
        if xy is None:
            m.action, m.points = Marker.DELETE, []
        else:
            m.action, m.points = Marker.ADD, pool.take(xy, MARKER_Z + 0.01)
