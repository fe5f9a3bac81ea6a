# superodom_pipeline: the pipeline every front end shares (file source in `superodom run`, the
# live nodes, the embedding API) and `superodom run` itself.
add_library(superodom_pipeline STATIC pipeline.cpp map_accumulator.cpp run.cpp stop_signals.cpp)
target_include_directories(superodom_pipeline PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_pipeline
  PUBLIC superodom_estimator superodom_io superodom_config superodom_host
  PRIVATE superodom_ros2 nlohmann_json::nlohmann_json Threads::Threads)

# superodom_runtime: the public embedding API (include/superodom/runtime.hpp) as a shared
# library. The core is linked in statically and kept private: the version script exports the
# superodom::runtime namespace only, so an embedding program sees no Ceres, PCL or core symbol.
add_library(superodom_runtime SHARED runtime_api.cpp)
add_library(superodom::runtime ALIAS superodom_runtime)
add_dependencies(superodom_runtime superodom_plugin_process)
target_include_directories(superodom_runtime PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(superodom_runtime
  PUBLIC superodom_sdk
  PRIVATE superodom_pipeline Boost::boost ${CMAKE_DL_LIBS})
target_link_options(superodom_runtime PRIVATE
  -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/runtime.map -Wl,--no-undefined)
set_target_properties(superodom_runtime PROPERTIES
  EXPORT_NAME runtime
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/runtime.map
  # The in-tree plugins are found beside the library (lib/superodom/plugins): fixed "lib",
  # as for the plugins and the CLI.
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
install(FILES include/superodom/runtime.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/superodom)
install(TARGETS superodom_runtime EXPORT superodom_runtimeTargets LIBRARY DESTINATION lib)
install(EXPORT superodom_runtimeTargets NAMESPACE superodom::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/superodom)

include(CMakePackageConfigHelpers)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/superodomConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/superodomConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/superodom)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/superodomConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/superodomConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/superodomConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/superodom)
