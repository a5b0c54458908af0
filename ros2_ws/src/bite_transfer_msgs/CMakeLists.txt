cmake_minimum_required(VERSION 3.8)
project(bite_transfer_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FoodGeometry.msg"
  "msg/MouthState.msg"
  "msg/CostWeights.msg"
  "msg/BitePlan.msg"
  "msg/BiteEvent.msg"
  "msg/BiteRecord.msg"
  "srv/PlanBite.srv"
  "srv/PerceiveFood.srv"
  "srv/SetFood.srv"
  "srv/SetPerson.srv"
  "action/CalibrateFT.action"
  "action/ExecuteBite.action"
  "action/Feed.action"
  DEPENDENCIES std_msgs geometry_msgs sensor_msgs shape_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
