cmake_minimum_required(VERSION 3.8)
project(unbolt_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ActionPrimitive.msg"
  "msg/SymbolicReading.msg"
  "msg/EpisodeStart.msg"
  "msg/EpisodeEnd.msg"
  "msg/GroundTruth.msg"
  "msg/Belief.msg"
  "action/RunPrimitive.action"
  "srv/StartEpisode.srv"
  DEPENDENCIES builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
