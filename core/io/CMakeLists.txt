# superodom_io: measurements, data sources (ROS1 bag, EuRoC), the bag writer, trajectory files
# and atomic file output.
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
add_library(superodom_io STATIC
  measurement.cpp
  atomic_file.cpp
  trajectory_io.cpp)
target_include_directories(superodom_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_io
  PUBLIC superodom::sdk Eigen3::Eigen
  PRIVATE ${OpenCV_LIBS})
