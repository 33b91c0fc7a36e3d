cmake_minimum_required(VERSION 3.8)
project(unbolt_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ActionPrimitive.msg"
  "msg/SymbolicReading.msg"
  "msg/EpisodeStart.msg"
  "msg/EpisodeEnd.msg"
  "msg/GroundTruth.msg"
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
