add_executable(superodom main.cpp commands.cpp)
target_link_libraries(superodom PRIVATE superodom_core superodom_sweep CLI11::CLI11)
# Out-of-process plugins (plugin-check, "isolation": "process") run in this helper.
add_dependencies(superodom superodom_plugin_process)
if(SUPERODOM_ROS1_NODE)
  # `superodom ros` (core/ros1): the live node.
  target_sources(superodom PRIVATE ros_command.cpp)
  target_link_libraries(superodom PRIVATE superodom_ros1)
  target_compile_definitions(superodom PRIVATE SUPERODOM_WITH_ROS1=1)
endif()
if(SUPERODOM_ROS2_NODE)
  # `superodom ros2` (core/ros2live): the live node over Cyclone DDS.
  target_sources(superodom PRIVATE ros2_command.cpp)
  target_link_libraries(superodom PRIVATE superodom_ros2live)
  target_compile_definitions(superodom PRIVATE SUPERODOM_WITH_ROS2=1)
endif()
target_include_directories(superodom PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(superodom PRIVATE SUPERODOM_VERSION="${PROJECT_VERSION}")
# The live node links the runtime library (installed in <prefix>/lib): found relative to the
# installed CLI, wherever the prefix is.
set_target_properties(superodom PROPERTIES INSTALL_RPATH "$ORIGIN/../lib")
install(TARGETS superodom RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
