cmake_minimum_required(VERSION 3.8)
project(mts_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SheetState.msg"
  "msg/LineEdge.msg"
  "msg/LineEdgeArray.msg"
  "msg/EncoderCounts.msg"
  "msg/LoadCellRaw.msg"
  "msg/StepperOutput.msg"
  "msg/SpeedCommand.msg"
  "msg/Slip.msg"
  "msg/ControllerState.msg"
  "msg/PlantTruth.msg"
  "msg/RollerSpeeds.msg"
  "msg/Segment.msg"
  "msg/DriveHeartbeat.msg"
  "srv/SetTargetSpeed.srv"
  "srv/CalibrateSpan.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
