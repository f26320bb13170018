"""The physics node ``/world``: steps the shared simulation and publishes the scene.

Parameters: every row of the parameter table with ``node == 'world'``. Interface (names relative
to the node's namespace; ``/clock`` is absolute):

- subscribes ``cmd_vel`` (geometry_msgs/Twist), ``joy`` (sensor_msgs/Joy);
- services ``~/reset`` (std_srvs/Trigger), ``~/pause`` (std_srvs/SetBool), ``~/step`` (Trigger);
- publishes ``/clock``, ``avatar/odom``, ``map`` (latched), ``markers``, ``diagnostics``, ``events``.

Per-step topics, ``/clock`` too, are built and sent only while someone subscribes (the level
markers and ``map`` on a level change in any case, as they are latched); who subscribes is kept
from DDS matched events (:mod:`.readers`). See docs/ros.md for types, units and frames.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Joy
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from . import messages as M
from .params_bridge import ParamGuard, declare_from_table
from .readers import Readers
from .state_msgs import DynamicMarkersBuilder, OdometryBuilder, clock_cdr

__all__ = ["WorldNode", "LATCHED_QOS", "STEP_QOS_DEPTH", "DIAGNOSTICS_PERIOD_S"]

#: Transient-local, reliable, depth 1: a late subscriber (with the same durability) gets the last.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock and avatar/odom keep this many unacknowledged steps for a reader that lags (reliable): an
#: unpaced sim runs thousands of steps a second, and a trainer wants every one of them.
STEP_QOS_DEPTH = 1000
DIAGNOSTICS_PERIOD_S = 1.0  # s (wall) between /diagnostics messages and level-marker refreshes
WARN_THROTTLE_S = 2.0  # s between repeated warnings about ignored input


class WorldNode(Node):
    def __init__(self, **kwargs):
        super().__init__("world", **kwargs)
        self.initial = declare_from_table(self, "world")  # ParamError on a bad override
        self.session = None
        self._timer = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._odom_msg, self._markers_msg = OdometryBuilder(), DynamicMarkersBuilder()
        self._readers = Readers()

    # --- set-up ---------------------------------------------------------------------------------
    def attach(self, session) -> None:
        """Connect to the shared SimSession: parameters, topics, services, timers."""
        self.session = session
        guard = ParamGuard("world", lambda: session.current("world"), session.set_params)
        self.add_pre_set_parameters_callback(guard.pre_set)
        self.add_on_set_parameters_callback(guard.on_set)

        readers = self._readers
        self.pub_clock = readers.publisher(self, "clock", ClockMsg, "/clock", STEP_QOS_DEPTH)
        # Serialised bytes straight to the native publisher: Publisher.publish adds a use-count
        # guard and type checks on every step; this node's publishers live until the spin ended.
        self._send_clock = self.pub_clock.handle.publish_raw
        self.pub_odom = readers.publisher(self, "odom", Odometry, "avatar/odom", STEP_QOS_DEPTH)
        self.pub_map = self.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        # Two writers on /markers, both latched: the level (CUBE_LIST, sent at start, on a level
        # change and refreshed each second for volatile subscribers) and the moving parts.
        self.pub_level_markers = self.create_publisher(MarkerArray, "markers", LATCHED_QOS)
        self.pub_markers = readers.publisher(self, "markers", MarkerArray, "markers", LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.pub_events = readers.publisher(self, "events", String, "events", 50)

        self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, 10)
        self.create_subscription(Joy, "joy", self._on_joy, 10)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(SetBool, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/step", self._srv_step)

        session.on_state.append(self._publish_state)
        session.on_level.append(self._publish_level)
        session.on_timing.append(self._make_timer)
        self._make_timer()
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics, clock=self._steady)
        self._publish_level()
        self._publish_state([], force=True)  # latched: a later subscriber sees the start

    def _make_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        # Wall (steady) clock: the node publishes /clock itself, so it must never wait on it.
        self._timer = self.create_timer(self.session.tick_period(), self._on_tick, clock=self._steady)

    # --- callbacks --------------------------------------------------------------------------------
    def _on_tick(self) -> None:
        self.session.tick(time.monotonic())

    def _on_cmd_vel(self, msg: Twist) -> None:
        reason = self.session.on_cmd_vel(msg.linear.x, msg.linear.y, msg.linear.z, time.monotonic(),
                                         angular_z=msg.angular.z)
        if reason:
            self.get_logger().warning(f"ignored /cmd_vel: {reason}", throttle_duration_sec=WARN_THROTTLE_S)

    def _on_joy(self, msg: Joy) -> None:
        reason, done = self.session.on_joy(msg.axes, msg.buttons, time.monotonic())
        if reason:
            self.get_logger().warning(f"ignored /joy: {reason}", throttle_duration_sec=WARN_THROTTLE_S)
        for text in done:
            self.get_logger().info(f"joy {text}")

    def _srv_reset(self, request, response):
        rep = self.session.reset()
        response.success, response.message = rep.ok, rep.message
        return response

    def _srv_pause(self, request, response):
        rep = self.session.set_paused(bool(request.data))
        response.success, response.message = rep.ok, rep.message
        return response

    def _srv_step(self, request, response):
        rep = self.session.step_once()
        response.success, response.message = rep.ok, rep.message
        return response

    def _on_diagnostics(self) -> None:
        s = self.session
        self.pub_diag.publish(M.diagnostics_msg(s.stats(), s.world.t, s.ros["sim.real_time_factor"]))
        if self.pub_level_markers.get_subscription_count():
            self.pub_level_markers.publish(self._level_markers)
            if s.paused:  # no steps publish the moving parts now; a new subscriber gets them here
                self.pub_markers.publish(self._markers_msg.build(s.world, s.world.t))

    # --- publishing -------------------------------------------------------------------------------
    def _publish_level(self) -> None:
        s = self.session
        self.pub_map.publish(M.occupancy_grid_msg(s.level, s.world.t))
        self._level_markers = M.level_markers_msg(s.level, s.world.t)
        self.pub_level_markers.publish(self._level_markers)

    def _publish_state(self, events, force: bool = False) -> None:
        # Only to matched subscribers, /clock too: for a volatile topic that loses nobody
        # anything, as no late subscriber gets earlier messages (a client on sim time subscribes).
        if not (self._readers.any or force):
            return
        world = self.session.world
        t = world.t
        readers = self._readers.count
        if force or readers["clock"]:
            self._send_clock(clock_cdr(t))
        if readers["odom"]:
            self.pub_odom.publish(self._odom_msg.build(world, t))
        if force or readers["markers"]:
            self.pub_markers.publish(self._markers_msg.build(world, t))
        if events and readers["events"]:
            for event in events:
                self.pub_events.publish(M.event_msg(event))
