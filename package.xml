<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rfnn_control</name>
  <version>0.1.0</version>
  <description>Two-link direct-drive arm with joint friction and actuator deadzone, controlled by
    backstepping + recurrent fuzzy neural network with deadzone and elasto-plastic friction
    estimators (Park and Han, IET Control Theory and Applications, 2011).</description>
  <maintainer email="dev@rfnn.local">rfnn_control developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosidl_parser</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- third-party Python (rosdep keys of ros/rosdistro; the pip keys install lz4 and
       zstandard / backports.zstd too, which the bag reader's salvage path imports) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-markdown</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- rfnn animate's MP4 (without it, the imageio-ffmpeg wheel's static build is used) -->
  <exec_depend>ffmpeg</exec_depend>
  <!-- No rosdep rule exists for these (Jazzy, rosdistro 8468e88): the optional features that
       need them are installed with pip (docs/nodes.md, "Dependencies"):
       dask[distributed], pyarrow (rfnn study), optuna, cmaes (rfnn tune),
       foxglove-sdk (foxglove_node, rfnn sim foxglove), imageio-ffmpeg (MP4 fallback). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-websocket</test_depend>
  <test_depend>pinocchio</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
