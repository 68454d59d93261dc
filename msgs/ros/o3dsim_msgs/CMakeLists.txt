cmake_minimum_required(VERSION 3.8)
project(o3dsim_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Instance.msg"
  "msg/InstanceArray.msg"
  "msg/QueryResult.msg"
  "msg/CommandStatus.msg"
  "msg/RgbdFrame.msg"
  "msg/LabelTable.msg"
  "msg/MapSnapshot.msg"
  "srv/Query.srv"
  "srv/LoadMap.srv"
  "srv/SaveMap.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
