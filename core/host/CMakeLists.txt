add_library(superodom_host STATIC plugin_host.cpp plugin_check.cpp plugin_guard.cpp)
target_include_directories(superodom_host PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_host PUBLIC superodom::sdk superodom_io Eigen3::Eigen
  PRIVATE Boost::boost Boost::filesystem ${CMAKE_DL_LIBS} Threads::Threads)
