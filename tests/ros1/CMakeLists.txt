# The live ROS 1 node (core/ros1): its input bookkeeping and covariance layouts as unit tests,
# and the node itself against a private ROS master, rosbag play and a rospy subscriber.
if(NOT SUPERODOM_BUILD_ROS1)
  return()
endif()
superodom_add_test(test_ros1_unit
  SOURCES live_input_test.cpp ros_covariance_test.cpp ros_config_test.cpp
  LIBS superodom_ros1_support superodom_config Eigen3::Eigen nlohmann_json::nlohmann_json)

if(NOT SUPERODOM_ROS1_NODE)
  return()
endif()
superodom_add_test(test_ros1_live
  SOURCES live_node_test.cpp
  LIBS superodom_io nlohmann_json::nlohmann_json Threads::Threads
  LABELS integration
  TIMEOUT 900)
add_dependencies(test_ros1_live superodom superodom_plugin_wheel superodom_plugin_lidar
  superodom_plugin_visual)
