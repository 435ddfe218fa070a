cmake_minimum_required(VERSION 3.16)
project(rosbag2_interfaces C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)

# The definitions of rosbag2's player and recorder services, field for field (wire
# compatibility with rosbag2's own clients and servers).
file(GLOB _msgs RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS "msg/*.msg")
file(GLOB _srvs RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS "srv/*.srv")
list(SORT _msgs)
list(SORT _srvs)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msgs} ${_srvs}
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
