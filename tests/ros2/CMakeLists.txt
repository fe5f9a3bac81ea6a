# ROS 2 bags (core/ros2): CDR, MCAP, sqlite3, rosbag2 directories, the rosbag2 source.
superodom_add_test(test_ros2_formats
  SOURCES cdr_messages_test.cpp mcap_test.cpp db3_bag_test.cpp
  LIBS superodom_ros2 PkgConfig::SQLITE3)
superodom_add_test(test_ros2_real_bags
  SOURCES real_bags_test.cpp
  LIBS superodom_ros2 RosbagStorage::RosbagStorage LABELS integration)
# The simulator's ROS 2 bags against its ROS 1 bag, through `superodom run` of every simulated
# deployment (one 8 s simulation per form, shared by the test processes).
superodom_add_test(test_ros2_sim_equivalence
  SOURCES sim_equivalence_test.cpp
  LIBS superodom_ros2 superodom_sim LABELS integration TIMEOUT 900)
add_dependencies(test_ros2_sim_equivalence superodom superodom_plugin_lidar superodom_plugin_visual
  superodom_plugin_wheel)
