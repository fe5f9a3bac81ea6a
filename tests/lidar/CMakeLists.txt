# tests/lidar: the LiDAR odometry plugin (plugins/lidar).
superodom_add_test(test_lidar_octree SOURCES test_dynamic_octree_map.cpp LIBS superodom_lidar_core)
superodom_add_test(test_lidar_pca SOURCES test_pca_features.cpp LIBS superodom_lidar_core)
superodom_add_test(test_lidar_icp SOURCES test_multi_metric_icp.cpp LIBS superodom_lidar_core)
superodom_add_test(test_lidar_degeneracy SOURCES test_degeneracy.cpp LIBS superodom_lidar_core)
