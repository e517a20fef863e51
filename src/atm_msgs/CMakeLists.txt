cmake_minimum_required(VERSION 3.16)
project(atm_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

set(msg_files
  "msg/AircraftState.msg"
  "msg/AircraftStateArray.msg"
  "msg/AircraftCommand.msg"
  "msg/Waypoint.msg"
  "msg/FlightPlan.msg"
  "msg/FlightPlanArray.msg"
  "msg/WindPolynomial.msg"
  "msg/WindField.msg"
  "msg/WeatherCell.msg"
  "msg/WeatherSnapshot.msg"
  "msg/WeatherForecast.msg"
  "msg/ConflictAdvisory.msg"
  "msg/ConflictAdvisoryArray.msg"
  "msg/WeatherAdvisory.msg"
  "msg/WeatherAdvisoryArray.msg"
  "msg/TrajectoryPlan.msg"
  "msg/TrajectoryPlanArray.msg"
  "msg/ScheduledArrival.msg"
  "msg/RunwaySchedule.msg"
)

set(srv_files
  "srv/QueryPolicy.srv"
)

set(action_files
  "action/PlanTrajectory.action"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  ${srv_files}
  ${action_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
