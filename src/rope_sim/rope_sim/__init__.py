"""rope_sim: rope physics in a 2D side-view platformer scene, with ROS 2 nodes and Rerun logging."""
__version__ = "0.1.0"
