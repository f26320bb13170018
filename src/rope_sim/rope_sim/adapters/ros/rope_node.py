"""The rope node ``/rope``: rope parameters, fire/release, and the rope's state.

It holds no physics of its own: the rope's bodies live in the avatar's pymunk space inside the
World that the /world node steps (both nodes share one SimSession in the ``sim`` process), and
this node publishes after every step the /world node runs.

- parameters: every row of the parameter table with ``node == 'rope'`` (``rope.*``);
- services ``~/fire``, ``~/release`` (std_srvs/Trigger);
- publishes ``~/path`` (nav_msgs/Path), ``~/length``, ``~/rest_length``, ``~/tension``
  (std_msgs/Float64), each only while someone subscribes (kept by :mod:`.readers`).
"""
from __future__ import annotations

import math
import time

from nav_msgs.msg import Path
from rclpy.node import Node
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from . import messages as M
from .params_bridge import ParamGuard, declare_from_table
from .readers import Readers
from .state_msgs import FloatBuilder, RopePathBuilder

__all__ = ["RopeNode"]


class RopeNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rope", **kwargs)
        self.initial = declare_from_table(self, "rope")  # ParamError on a bad override
        self.session = None
        self._path_msg = RopePathBuilder()
        self._length_msg, self._rest_msg, self._tension_msg = FloatBuilder(), FloatBuilder(), FloatBuilder()
        self._readers = Readers()

    def attach(self, session) -> None:
        self.session = session
        guard = ParamGuard("rope", lambda: session.current("rope"), session.set_params)
        self.add_pre_set_parameters_callback(guard.pre_set)
        self.add_on_set_parameters_callback(guard.on_set)
        readers = self._readers
        self.pub_path = readers.publisher(self, "path", Path, "~/path", 10)
        self.pub_length = readers.publisher(self, "length", Float64, "~/length", 10)
        self.pub_rest = readers.publisher(self, "rest", Float64, "~/rest_length", 10)
        self.pub_tension = readers.publisher(self, "tension", Float64, "~/tension", 10)
        self.create_service(Trigger, "~/fire", self._srv_fire)
        self.create_service(Trigger, "~/release", self._srv_release)
        session.on_state.append(self._publish_state)
        self._publish_state([])

    def _srv_fire(self, request, response):
        result = self.session.fire(time.monotonic())
        response.success, response.message = bool(result.ok), result.message()
        self.get_logger().info(f"fire: {response.message}")
        return response

    def _srv_release(self, request, response):
        rep = self.session.release()
        response.success, response.message = rep.ok, rep.message
        return response

    def _publish_state(self, events) -> None:
        # Only to matched subscribers (volatile topics: nobody misses anything by it).
        if not self._readers.any:
            return
        readers, world = self._readers.count, self.session.world
        if readers["path"]:
            self.pub_path.publish(self._path_msg.build(world, world.t))
        length, rest, tension = M.rope_scalars(world)
        for key, pub, msg, value in (("length", self.pub_length, self._length_msg, length),
                                     ("rest", self.pub_rest, self._rest_msg, rest),
                                     ("tension", self.pub_tension, self._tension_msg,
                                      tension if math.isfinite(tension) else math.nan)):
            if readers[key]:
                pub.publish(msg.build(value))
