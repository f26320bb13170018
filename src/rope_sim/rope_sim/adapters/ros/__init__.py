"""ROS 2 side of the ``sim`` executable: the /world and /rope nodes and what they share.

- :mod:`.sim_core` - the stepping object both nodes share (World, input watchdog, pause/step,
  pacing, Rerun observer); no rclpy;
- :mod:`.params_bridge` - ROS parameters declared and validated from the parameter table, and the
  generated ``config/rope_sim.yaml``;
- :mod:`.messages` - pure conversions from the world's state to ROS messages;
- :mod:`.world_node`, :mod:`.rope_node` - the two nodes.

Importing this package imports nothing heavy; import the submodules you need.
"""
