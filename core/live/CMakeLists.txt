# superodom_live: the transport-independent part of the live nodes (live_core.h), shared by
# `superodom ros` (core/ros1) and `superodom ros2` (core/ros2live). No client library: messages
# are the ROS 1 message structs (headers and rostime come with rosbag_storage).
if(NOT SUPERODOM_ROS1_NODE AND NOT SUPERODOM_ROS2_NODE)
  return()
endif()
add_library(superodom_live STATIC live_core.cpp)
target_include_directories(superodom_live PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_live
  PUBLIC superodom_config superodom_ros1_support superodom_runtime RosbagStorage::RosbagStorage
  PRIVATE superodom_io superodom_host Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
