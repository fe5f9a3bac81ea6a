# zlib: the EuRoC tests write PNGs too large to hold decoded (streamed deflate).
find_package(ZLIB REQUIRED)
superodom_add_test(test_io_files
  SOURCES atomic_file_test.cpp output_set_test.cpp trajectory_io_test.cpp
  LIBS superodom_io)
superodom_add_test(test_io_sources
  SOURCES source_order_test.cpp rosbag_source_test.cpp rosbag_writer_test.cpp
          point_cloud_decode_test.cpp euroc_source_test.cpp
  LIBS superodom_io ZLIB::ZLIB)
# Livox CustomMsg in ROS 1 bags (the test writes them with rosbag_storage).
superodom_add_test(test_io_livox
  SOURCES livox_ros1_test.cpp
  LIBS superodom_io RosbagStorage::RosbagStorage)
