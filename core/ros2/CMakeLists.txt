# superodom_ros2: ROS 2 bags without ROS 2: CDR, MCAP and sqlite3 storage, rosbag2 directories
# (metadata.yaml), the "rosbag2" source and the topic readers used by evaluation. The decoded
# messages are the ROS 1 message structs of core/io's conversions (header-only ROS 1 message
# packages), so both bag kinds give the same Measurements.
#
# superodom_io's source factory creates the rosbag2 source and this library builds on
# superodom_io's sources: the two static libraries depend on each other (CMake repeats them on
# the link line).
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET GLOBAL sqlite3)
find_package(ZLIB REQUIRED)
find_package(yaml-cpp REQUIRED)
add_library(superodom_ros2 STATIC
  cdr.cpp
  compression.cpp
  storage.cpp
  mcap_reader.cpp
  mcap_writer.cpp
  db3.cpp
  ros2_messages.cpp
  rosbag2_reader.cpp
  rosbag2_source.cpp
  rosbag2_writer.cpp
  rosbag2_topics.cpp)
target_include_directories(superodom_ros2 PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_ros2
  PUBLIC superodom_io superodom::sdk Eigen3::Eigen RosbagStorage::RosbagStorage
  PRIVATE PkgConfig::ZSTD PkgConfig::LZ4 PkgConfig::SQLITE3 ZLIB::ZLIB yaml-cpp)
