cmake_minimum_required(VERSION 3.8)
project(dicycle_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/WheelTorque.msg"
  "msg/RiderTorque.msg"
  "msg/PlantState.msg"
  "msg/TiltEstimate.msg"
  "msg/ControllerStatus.msg"
  "msg/SwingFrequency.msg"
  "msg/ResonanceMargin.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
