# superodom_ros2live: the live ROS 2 node behind `superodom ros2` (ros2_node.h), the live core
# (core/live) over Cyclone DDS (core/dds). No rclcpp.
if(NOT SUPERODOM_ROS2_NODE)
  return()
endif()
add_library(superodom_ros2live STATIC ros2_node.cpp)
target_include_directories(superodom_ros2live PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_ros2live
  PUBLIC superodom_config
  PRIVATE superodom_live superodom_dds superodom_io Threads::Threads)
