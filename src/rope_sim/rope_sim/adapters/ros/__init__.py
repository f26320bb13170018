"""ROS 2 side of the ``sim`` executable: the /world and /rope nodes and what they share.

No rclpy in these (the running simulation and its jobs):

- :mod:`.session` - :class:`~.session.SimSession`, the running simulation both nodes share;
- :mod:`.pacing` - fixed steps against the wall clock, or unpaced;
- :mod:`.inputs` - /cmd_vel and /joy to the avatar's input, and the input watchdog;
- :mod:`.param_split` - the parameter table split between the World and the node;
- :mod:`.world_swap` - a new World for a new level, at the same sim time;
- :mod:`.recording` - the optional Rerun recording;
- :mod:`.step_stats` - step time, real-time factor and CPU share for /diagnostics;
- :mod:`.sim_core` - checks of record.path, record.live and level.

With rclpy:

- :mod:`.spin` - start-up, the executor, and a clean shutdown on SIGINT/SIGTERM;
- :mod:`.params_bridge` - ROS parameters declared and validated from the parameter table, and the
  generated ``config/rope_sim.yaml``;
- :mod:`.messages`, :mod:`.state_msgs` - conversions from the world's state to ROS messages (the
  per-step ones into reused message objects);
- :mod:`.world_node`, :mod:`.rope_node` - the two nodes.

Importing this package imports nothing heavy; import the submodules you need.
"""
