# tests/lidar: the LiDAR odometry plugin (plugins/lidar).
superodom_add_test(test_lidar_octree SOURCES test_dynamic_octree_map.cpp LIBS superodom_lidar_core)
superodom_add_test(test_lidar_pca SOURCES test_pca_features.cpp LIBS superodom_lidar_core)
superodom_add_test(test_lidar_icp SOURCES test_multi_metric_icp.cpp LIBS superodom_lidar_core)
superodom_add_test(test_lidar_degeneracy SOURCES test_degeneracy.cpp LIBS superodom_lidar_core)
# Loads the built plugin module through the C ABI (dlopen) with a fake host written in the test.
superodom_add_test(test_lidar_plugin SOURCES test_lidar_plugin.cpp LIBS superodom::sdk Eigen3::Eigen ${CMAKE_DL_LIBS})
target_include_directories(test_lidar_plugin PRIVATE ${PROJECT_SOURCE_DIR}/plugins/lidar)
add_dependencies(test_lidar_plugin superodom_plugin_lidar)
superodom_add_test(test_lidar_odometry SOURCES test_lidar_odometry.cpp LIBS superodom_lidar_core)
add_dependencies(test_lidar_odometry superodom-lidar-align)
# NEES of the emitted factors against the simulator's ground truth (core/sim, fixed seed).
superodom_add_test(test_lidar_consistency SOURCES test_lidar_consistency.cpp LIBS superodom_lidar_core superodom_sim)
# 10 simulated minutes of the LiDAR pipeline on on-the-fly VLP-16 sweeps: RSS and map size flat.
superodom_add_test(test_lidar_memory SOURCES test_lidar_memory.cpp
  LIBS superodom_lidar_core superodom_sim LABELS long TIMEOUT 900)
# The PLY/PCD reader of superodom-lidar-align against garbage, lying and truncated files.
superodom_add_test(test_lidar_point_cloud_io SOURCES test_point_cloud_io.cpp LIBS superodom_lidar_core)
add_dependencies(test_lidar_point_cloud_io superodom-lidar-align)
# Zero, too-near, NaN, 2-million-point and reversed-time sweeps amid good ones (core/sim sweeps).
superodom_add_test(test_lidar_bad_sweeps SOURCES test_lidar_bad_sweeps.cpp
  LIBS superodom_lidar_core superodom_sim)
# The engine's own motion model (motion_prior "engine"): IMU-delta prediction, velocity updates.
superodom_add_test(test_lidar_motion_model SOURCES test_motion_model.cpp LIBS superodom_lidar_core)
# configs/sim_lidar_only.json through the CLI on 10 s stairwell and corridor bags (seed 7001):
# no divergence, no keyframe gap over 1 s.
superodom_add_test(test_lidar_only_run SOURCES test_lidar_only_run.cpp LABELS integration)
add_dependencies(test_lidar_only_run superodom superodom_plugin_lidar)
