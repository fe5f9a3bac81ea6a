# ROS 2 bags (core/ros2): CDR, MCAP, sqlite3, rosbag2 directories, the rosbag2 source.
superodom_add_test(test_ros2_formats
  SOURCES cdr_messages_test.cpp mcap_test.cpp db3_bag_test.cpp
  LIBS superodom_ros2 PkgConfig::SQLITE3)
superodom_add_test(test_ros2_real_bags
  SOURCES real_bags_test.cpp
  LIBS superodom_ros2 RosbagStorage::RosbagStorage LABELS integration)
