<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dicycle_cli</name>
  <version>0.1.0</version>
  <description>The dicycle command: the ros2 CLI's everyday verbs (topic, node, param, service, bag, run) on rclpy's graph API, for a workspace without the ros2 CLI.</description>
  <maintainer email="dicycle@example.invalid">dicycle developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>dicycle_common</exec_depend>
  <exec_depend>dicycle_analysis</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
