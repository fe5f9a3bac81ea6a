# Visual plugin tests: algorithms linked from superodom_visual_core, the module through dlopen.
foreach(_t test_camera_model test_front_end test_vio_jacobians test_vio_along_track)
  superodom_add_test(${_t} SOURCES ${_t}.cpp LIBS superodom_visual_core)
endforeach()
# Tests may use core (the fake host preintegrates the real IMU with core's ImuPreintegration).
foreach(_t test_vio_euroc)
  superodom_add_test(${_t} SOURCES ${_t}.cpp LIBS superodom_visual_core superodom_imu)
endforeach()
superodom_add_test(test_vio_plugin SOURCES test_vio_plugin.cpp
  LIBS superodom_visual_core superodom_imu ${CMAKE_DL_LIBS})
target_compile_definitions(test_vio_plugin PRIVATE
  SUPERODOM_VISUAL_PLUGIN_PATH="$<TARGET_FILE:superodom_plugin_visual>")
add_dependencies(test_vio_plugin superodom_plugin_visual)
# Simulated sequences (core/sim in memory): LiDAR depth and degradation on dark_room/white_wall.
superodom_add_test(test_vio_sim SOURCES test_vio_sim.cpp
  LIBS superodom_visual_core superodom_imu superodom_sim)
superodom_add_test(test_vio_consistency SOURCES test_vio_consistency.cpp
  LIBS superodom_visual_core superodom_imu superodom_sim)
superodom_add_test(test_vio_repeatability SOURCES test_vio_repeatability.cpp
  LIBS superodom_visual_core superodom_imu superodom_sim)
