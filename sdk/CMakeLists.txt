# The SDK: a C ABI header plus header-only C++ helpers. Depends on nothing.
add_library(superodom_sdk INTERFACE)
add_library(superodom::sdk ALIAS superodom_sdk)
target_include_directories(superodom_sdk INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(superodom_sdk INTERFACE cxx_std_17)
set_target_properties(superodom_sdk PROPERTIES EXPORT_NAME sdk)

install(DIRECTORY include/superodom DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS superodom_sdk EXPORT superodom_sdkTargets)
install(EXPORT superodom_sdkTargets NAMESPACE superodom::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/superodom_sdk)

include(CMakePackageConfigHelpers)
configure_package_config_file(superodom_sdkConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/superodom_sdkConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/superodom_sdk
  PATH_VARS SUPERODOM_PLUGIN_SUBDIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/superodom_sdkConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/superodom_sdkConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/superodom_sdkConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/superodom_sdk)
