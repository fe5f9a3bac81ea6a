# GPS plugin tests: the built module through the C ABI (expected ENU values from GeographicLib).
superodom_add_test(test_gps_plugin SOURCES test_gps_plugin.cpp
  LIBS Eigen3::Eigen superodom::sdk ${SUPERODOM_GEOGRAPHICLIB_LIBRARIES} ${CMAKE_DL_LIBS})
target_include_directories(test_gps_plugin PRIVATE ${PROJECT_SOURCE_DIR}
  ${SUPERODOM_GEOGRAPHICLIB_INCLUDE_DIRS})
target_compile_definitions(test_gps_plugin PRIVATE
  SUPERODOM_GPS_PLUGIN_PATH="$<TARGET_FILE:superodom_plugin_gps>")
add_dependencies(test_gps_plugin superodom_plugin_gps)
