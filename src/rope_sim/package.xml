<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rope_sim</name>
  <version>0.1.0</version>
  <description>
    Rope physics in a 2D side-view platformer scene (spring, rigid and straight
    ropes between an avatar and static terrain) with ROS 2 nodes, keyboard
    teleoperation, scenarios, replay, benchmarks and Rerun logging.
  </description>
  <maintainer email="rope_sim@example.com">rope_sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <!-- ROS client library and message packages used by the nodes -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/rope_sim.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python libraries (rosdep keys; the *-pip keys install from PyPI) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pymunk-pip</exec_depend>
  <!-- numba (compiled rope kernels) from PyPI: Debian's python3-numba (0.56) predates numpy 2.4;
       pip install numba==0.68.1 (brings llvmlite 0.50.0), see docs/install.md -->
  <exec_depend>python3-numba-pip</exec_depend>
  <exec_depend>python3-rerun-sdk-pip</exec_depend>
  <!-- Tiled maps are read by pytiled-parser (pure Python; needs attrs and typing-extensions).
       It has no rosdep key: install it with pip, pinned as in requirements.txt:
       pip install pytiled-parser==2.2.9 attrs==26.1.0 typing-extensions==4.16.0 -->
  <!-- Optional, only for sweeps on a Dask cluster (rope_sim.sweep with a scheduler address):
       pip install dask==2026.8.0 distributed==2026.8.0 (the pins of requirements.txt); the local
       process pool needs threadpoolctl and tqdm (pure Python): pip install threadpoolctl==3.8.0 tqdm==4.70.1. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- The test suite runs the linter over src/ and tests/ (tests/tools/test_lint.py, ruff.toml).
       ruff has no rosdep key: install it next to the Python that runs the tests, pinned as in
       requirements.txt: pip install ruff==0.17.5 -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
