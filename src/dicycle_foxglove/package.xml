<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dicycle_foxglove</name>
  <version>0.1.0</version>
  <description>A Foxglove bridge node on the Foxglove SDK: serves the dicycle graph's topics (CDR, with their ros2msg definitions) over a WebSocket on localhost, and takes a client's rider torque (Foxglove's Publish or Teleop panel) onto rider_torque as a declared external rider. Ships a Foxglove layout generated from dicycle_foxglove/layout.py.</description>
  <maintainer email="dicycle@example.invalid">dicycle developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>dicycle_common</exec_depend>
  <exec_depend>dicycle_msgs</exec_depend>
  <exec_depend>dicycle_analysis</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
