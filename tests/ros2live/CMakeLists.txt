# The live ROS 2 node (core/ros2live): its deployment keys as a unit test, and the node itself
# against the tests' own ROS 2 peer over Cyclone DDS (ros2_peer: a bag player and recorder, no
# rclcpp) on the loopback interface, in a DDS domain of the test's own.
if(NOT SUPERODOM_ROS2_NODE)
  return()
endif()
superodom_add_test(test_ros2live_config SOURCES ros2_config_test.cpp LIBS superodom_config
  superodom_dds nlohmann_json::nlohmann_json)

add_executable(ros2_peer ros2_peer.cpp)
target_link_libraries(ros2_peer PRIVATE superodom_dds RosbagStorage::RosbagStorage
  nlohmann_json::nlohmann_json Threads::Threads)
set_target_properties(ros2_peer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

superodom_add_test(test_ros2_live
  SOURCES live_ros2_test.cpp
  LIBS superodom_dds superodom_io nlohmann_json::nlohmann_json Threads::Threads
  LABELS integration
  TIMEOUT 600)
add_dependencies(test_ros2_live superodom ros2_peer superodom_plugin_lidar)
