cmake_minimum_required(VERSION 3.8)
project(map_scorer_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Detection.msg"
  "msg/DetectionSources.msg"
  "msg/Detections.msg"
  "msg/Landmark.msg"
  "msg/LandmarkMap.msg"
  "msg/MatchedLandmark.msg"
  "msg/MatchedLandmarks.msg"
  "msg/ScoredLandmark.msg"
  "msg/ScoredMap.msg"
  "srv/PruneMap.srv"
  "srv/SaveMap.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
