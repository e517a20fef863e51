<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atm_bringup</name>
  <version>0.1.0</version>
  <description>Launch files, parameters and the demo that runs the ATM decision-support graph.</description>
  <maintainer email="maintainers@atm-decision-support.org">ATM decision-support maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>atm_common</exec_depend>
  <exec_depend>atm_sim</exec_depend>
  <exec_depend>atm_trajectory</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rviz2</exec_depend>            <!-- use_rviz:=true -->
  <exec_depend>tf2_ros</exec_depend>          <!-- use_rviz:=true: the frame RViz shows -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>atm_msgs</exec_depend>
  <exec_depend>atm_reach</exec_depend>
  <exec_depend>atm_runway</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
