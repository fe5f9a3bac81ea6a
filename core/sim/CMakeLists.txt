# superodom_sim: deterministic multi-sensor simulator of the paper's degraded environments
# (worlds, trajectories, IMU / VLP-16 / camera / wheel / GNSS models, ROS 1 / ROS 2 bag output).
find_path(GEOGRAPHICLIB_INCLUDE_DIR GeographicLib/LocalCartesian.hpp REQUIRED)
find_library(GEOGRAPHICLIB_LIBRARY NAMES Geographic GeographicLib REQUIRED)
add_library(superodom_sim STATIC
  trajectory.cpp
  world.cpp
  sensors.cpp
  scenario.cpp
  simulator.cpp
  bag_output.cpp)
target_include_directories(superodom_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(superodom_sim PRIVATE ${GEOGRAPHICLIB_INCLUDE_DIR})
target_link_libraries(superodom_sim
  PUBLIC superodom_io superodom::sdk Eigen3::Eigen Threads::Threads
  PRIVATE superodom_ros2
  PRIVATE RosbagStorage::RosbagStorage ${GEOGRAPHICLIB_LIBRARY})
