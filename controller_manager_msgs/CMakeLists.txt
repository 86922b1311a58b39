cmake_minimum_required(VERSION 3.16)
project(controller_manager_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(lifecycle_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/ChainConnection.msg
  msg/ControllerManagerActivity.msg
  msg/ControllerState.msg
  msg/HardwareComponentState.msg
  msg/HardwareInterface.msg
  msg/NamedLifecycleState.msg
  srv/CleanupController.srv
  srv/ConfigureController.srv
  srv/ListControllerTypes.srv
  srv/ListControllers.srv
  srv/ListHardwareComponents.srv
  srv/ListHardwareInterfaces.srv
  srv/LoadController.srv
  srv/ReloadControllerLibraries.srv
  srv/SetHardwareComponentState.srv
  srv/SwitchController.srv
  srv/UnloadController.srv
  DEPENDENCIES builtin_interfaces lifecycle_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
