<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dicycle_plant</name>
  <version>0.1.0</version>
  <description>Planar dynamics of the dicycle and its rider (full three-body and simplified wheel-pendulum models) and the plant node.</description>
  <maintainer email="dicycle@example.invalid">dicycle developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>dicycle_common</exec_depend>
  <exec_depend>dicycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
