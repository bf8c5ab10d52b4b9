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

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-markdown</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
