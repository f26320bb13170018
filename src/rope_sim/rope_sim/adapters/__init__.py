"""ROS 2 adapters: the nodes and helpers that connect the rclpy-free core to ROS 2."""
