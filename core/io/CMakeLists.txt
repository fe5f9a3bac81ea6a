# superodom_io: measurements, data sources (ROS1 bag, EuRoC), the bag writer, trajectory files
# and atomic file output. rosbag_storage and OpenCV stay private: no ROS or OpenCV type appears
# in a public header.
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
add_library(superodom_io STATIC
  measurement.cpp
  atomic_file.cpp
  output_set.cpp
  trajectory_io.cpp
  source.cpp
  point_cloud_decode.cpp
  ros_message_convert.cpp
  livox_convert.cpp
  rosbag_source.cpp
  rosbag_writer.cpp
  euroc_source.cpp
  image_header.cpp)
target_include_directories(superodom_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_io
  PUBLIC superodom::sdk Eigen3::Eigen
  PRIVATE RosbagStorage::RosbagStorage ${OpenCV_LIBS})
# makeSource() creates "rosbag2" sources from core/ros2 (which itself builds on this library).
target_link_libraries(superodom_io PRIVATE superodom_ros2)
