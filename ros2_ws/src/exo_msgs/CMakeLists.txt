# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.16)
project(exo_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AnkleSensors.msg"
  "msg/PlantGroundTruth.msg"
  "msg/TorqueSetpoint.msg"
  "msg/MotorCommand.msg"
  "msg/GaitPhase.msg"
  "msg/StrideSummary.msg"
  "msg/BreathSample.msg"
  "msg/MetabolicEstimate.msg"
  "msg/OptimizerStatus.msg"
  "msg/ArmState.msg"
  "msg/ArmCommand.msg"
  "msg/HumanForce.msg"
  "msg/FaultStatus.msg"
  "msg/KneeAnkleSensors.msg"
  "msg/HipSensors.msg"
  "msg/DriveState.msg"
  "srv/SetCondition.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
