add_library(superodom_host STATIC plugin_host.cpp plugin_check.cpp plugin_guard.cpp
  plugin_process.cpp)
target_include_directories(superodom_host PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_host PUBLIC superodom::sdk superodom_io Eigen3::Eigen
  PRIVATE Boost::boost Boost::filesystem ${CMAKE_DL_LIBS} Threads::Threads)
# The child process an out-of-process plugin runs in (core/host/plugin_process.h): small, so that
# it starts in milliseconds (the superodom CLI links ~190 shared libraries). Beside the CLI.
add_executable(superodom_plugin_process plugin_process_main.cpp)
target_link_libraries(superodom_plugin_process PRIVATE superodom_host)
set_target_properties(superodom_plugin_process PROPERTIES OUTPUT_NAME superodom-plugin-process)
install(TARGETS superodom_plugin_process RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
