# superodom_ros1: the live ROS 1 node behind `superodom ros` (ros_node.h), a thin adapter over
# the embedding API (superodom_runtime). roscpp stays private: no ROS type in a public header.
# superodom_ros1_support: its ROS-free parts (input bookkeeping, covariance layouts).
if(NOT SUPERODOM_BUILD_ROS1)
  return()
endif()
add_library(superodom_ros1_support STATIC live_input.cpp ros_covariance.cpp)
target_include_directories(superodom_ros1_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_ros1_support PRIVATE Eigen3::Eigen)
if(NOT SUPERODOM_ROS1_NODE)
  return()
endif()

add_library(superodom_ros1 STATIC ros_node.cpp)
target_include_directories(superodom_ros1 PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_ros1
  PUBLIC superodom_config
  PRIVATE superodom_ros1_support superodom_runtime superodom_io superodom_host Roscpp::Roscpp
          Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
