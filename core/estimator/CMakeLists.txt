add_library(superodom_estimator STATIC estimator.cpp outputs.cpp
  shared_information.cpp timing_sketch.cpp)
target_include_directories(superodom_estimator PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_estimator
  PUBLIC superodom_config superodom_host superodom_imu superodom_graph superodom_io
  PRIVATE nlohmann_json::nlohmann_json Boost::boost Threads::Threads)
