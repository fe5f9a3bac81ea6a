# superodom_dds: ROS 2 on the wire without rclcpp. The ROS 2 messages superodom reads and writes
# are DDS types (idl/*.idl, written from the public ROS 2 message definitions) compiled by
# Cyclone DDS's idlc; dds_transport.h gives a participant restricted to one interface, and
# readers/writers with ROS 2's topic names ("rt/<name>") and QoS profiles. ros2_convert.h maps
# the DDS samples to and from the ROS 1 message structs the rest of the code converts, so that
# both ROS generations share one conversion layer (core/io/ros_message_convert.h).
if(NOT SUPERODOM_BUILD_DDS)
  return()
endif()
set(_idl builtin_interfaces std_msgs geometry_msgs sensor_msgs nav_msgs tf2_msgs diagnostic_msgs
  rosgraph_msgs)
set(_idl_files)
foreach(_f ${_idl})
  list(APPEND _idl_files ${CMAKE_CURRENT_SOURCE_DIR}/idl/${_f}.idl)
endforeach()
idlc_generate(TARGET superodom_ros2_idl FILES ${_idl_files} DEFAULT_EXTENSIBILITY final
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/idl)

# idlc's target is an INTERFACE library whose generated C sources would be compiled again by
# every consumer (and are not visible as generated outside this folder): compile them once here.
add_library(superodom_ros2_types STATIC)
target_link_libraries(superodom_ros2_types PRIVATE superodom_ros2_idl PUBLIC CycloneDDS::ddsc)
target_include_directories(superodom_ros2_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
set_target_properties(superodom_ros2_types PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(superodom_dds STATIC dds_transport.cpp ros2_convert.cpp)
target_include_directories(superodom_dds PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_dds PUBLIC superodom_ros2_types CycloneDDS::ddsc
  RosbagStorage::RosbagStorage)
