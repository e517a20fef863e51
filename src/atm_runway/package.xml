<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atm_runway</name>
  <version>0.1.0</version>
  <description>Runway-configuration switching and arrival scheduling after thesis chapter 5: wind feasibility of runway configurations and the switch window (Stage 1), arrival speeds, holds and landing times per switch time by an exact first-come-first-served algorithm and a HiGHS MILP (Stage 2).</description>
  <maintainer email="maintainers@atm-decision-support.org">ATM decision-support maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>atm_msgs</exec_depend>
  <exec_depend>atm_common</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- highspy (HiGHS) is not packaged by Debian/ROS: pip install highspy==1.16.0 (see README). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
