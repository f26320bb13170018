"""The rope node ``/rope``: rope parameters, fire/release, and the rope's state.

It holds no physics of its own: the rope's bodies live in the avatar's pymunk space inside the
World that the /world node steps (both nodes share one SimCore in the ``sim`` process), and this
node publishes after every step the /world node runs.

- parameters: every row of the parameter table with ``node == 'rope'`` (``rope.*``);
- services ``~/fire``, ``~/release`` (std_srvs/Trigger);
- publishes ``~/path`` (nav_msgs/Path), ``~/length``, ``~/rest_length``, ``~/tension``
  (std_msgs/Float64).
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

__all__ = ["RopeNode"]


class RopeNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rope", **kwargs)
        self.initial = declare_from_table(self, "rope")  # ParamError on a bad override
        self.core = None

    def attach(self, core) -> None:
        self.core = core
        guard = ParamGuard("rope", lambda: core.current("rope"), core.set_params)
        self.add_pre_set_parameters_callback(guard.pre_set)
        self.add_on_set_parameters_callback(guard.on_set)
        self.pub_path = self.create_publisher(Path, "~/path", 10)
        self.pub_length = self.create_publisher(Float64, "~/length", 10)
        self.pub_rest = self.create_publisher(Float64, "~/rest_length", 10)
        self.pub_tension = self.create_publisher(Float64, "~/tension", 10)
        self.create_service(Trigger, "~/fire", self._srv_fire)
        self.create_service(Trigger, "~/release", self._srv_release)
        core.on_state.append(self._publish_state)
        self._publish_state([])

    def _srv_fire(self, request, response):
        result = self.core.fire(time.monotonic())
        response.success, response.message = bool(result.ok), result.message()
        self.get_logger().info(f"fire: {response.message}")
        return response

    def _srv_release(self, request, response):
        rep = self.core.release()
        response.success, response.message = rep.ok, rep.message
        return response

    def _publish_state(self, events) -> None:
        world = self.core.world
        self.pub_path.publish(M.rope_path_msg(world, world.t))
        length, rest, tension = M.rope_scalars(world)
        self.pub_length.publish(M.float_msg(length))
        self.pub_rest.publish(M.float_msg(rest))
        self.pub_tension.publish(M.float_msg(tension if math.isfinite(tension) else math.nan))
