cmake_minimum_required(VERSION 3.8)
project(eyehand_msgs)

if(CMAKE_COMPILER_IS_GNUCXX OR CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  add_compile_options(-Wall -Wextra -Wpedantic)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ArmControllerStatus.msg"
  "msg/GazeState.msg"
  "msg/FoveationResult.msg"
  "msg/GraspPlan.msg"
  "msg/GraspResult.msg"
  "msg/ObjectState.msg"
  "msg/SceneRequest.msg"
  "msg/SceneState.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
