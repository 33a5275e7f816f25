<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dicycle_batch</name>
  <version>0.1.0</version>
  <description>Batch engine: the lockstep node graph's pure cores (plant, IMUs, estimator, controller, rider profile) called in one process in the order the graph's messages impose, bit for bit the graph's run, with the same bag.</description>
  <maintainer email="dicycle@example.invalid">dicycle developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dicycle_common</exec_depend>
  <exec_depend>dicycle_msgs</exec_depend>
  <exec_depend>dicycle_plant</exec_depend>
  <exec_depend>dicycle_estimator</exec_depend>
  <exec_depend>dicycle_controller</exec_depend>
  <exec_depend>dicycle_analysis</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
