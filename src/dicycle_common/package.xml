<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dicycle_common</name>
  <version>0.1.0</version>
  <description>Node glue of the dicycle packages: parameter tables and defaults, the executor, the one node entry point, the loop's start gate, stamp pairing, the run summary, the domain exception.</description>
  <maintainer email="dicycle@example.invalid">dicycle developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
