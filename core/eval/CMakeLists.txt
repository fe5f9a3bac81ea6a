# superodom_eval: trajectory evaluation (association, alignment, ATE, RPE, plots) and the
# `eval` / `gnss-track` commands; trajectories from files or bag topics.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
# Debian ships GeographicLib without a CMake config; its FindGeographicLib.cmake lives in
# /usr/share/cmake/geographiclib.
find_path(GeographicLib_INCLUDE_DIR GeographicLib/LocalCartesian.hpp)
find_library(GeographicLib_LIBRARY GeographicLib)
if(NOT GeographicLib_INCLUDE_DIR OR NOT GeographicLib_LIBRARY)
  message(FATAL_ERROR "GeographicLib not found (apt-get install libgeographiclib-dev)")
endif()
add_library(superodom_eval STATIC
  trajectory_eval.cpp
  plot_canvas.cpp
  trajectory_plot.cpp
  eval_command.cpp
  bag_trajectory.cpp
  gnss_track.cpp)
target_include_directories(superodom_eval PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(superodom_eval SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIR})
target_link_libraries(superodom_eval
  PUBLIC superodom_io superodom_ros2 Eigen3::Eigen
  PRIVATE ${OpenCV_LIBS} ${GeographicLib_LIBRARY} nlohmann_json::nlohmann_json)
