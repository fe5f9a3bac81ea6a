# The "gps" plugin (libsuperodom_gps.so). Includes sdk/ and its own folder only.
# Debian ships GeographicLib's find module (not a config file) under /usr/share/cmake.
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED)

superodom_add_plugin(gps
  SOURCES gps_plugin.cpp gnss_position_model.cpp
  LIBS Eigen3::Eigen nlohmann_json::nlohmann_json ${GeographicLib_LIBRARIES})
target_include_directories(superodom_plugin_gps PRIVATE ${PROJECT_SOURCE_DIR}
  ${GeographicLib_INCLUDE_DIRS})
# For tests/gps, which computes the expected ENU values with GeographicLib itself.
set(SUPERODOM_GEOGRAPHICLIB_LIBRARIES ${GeographicLib_LIBRARIES} CACHE INTERNAL "")
set(SUPERODOM_GEOGRAPHICLIB_INCLUDE_DIRS ${GeographicLib_INCLUDE_DIRS} CACHE INTERNAL "")
