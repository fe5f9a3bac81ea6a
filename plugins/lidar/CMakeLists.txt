# plugins/lidar: LiDAR-inertial odometry (Super Odometry sec. IV-B).
#   superodom_lidar_core   static library with the algorithms (no ABI): octree map, PCA features,
#                          multi-metric ICP, degeneracy, scan preprocessing, the odometry pipeline
#   superodom_plugin_lidar the run-time plugin module (sdk/ C ABI only)
#   superodom-lidar-align  command-line registration of two PLY/PCD clouds
find_package(PCL 1.10 REQUIRED COMPONENTS common io)

add_library(superodom_lidar_core STATIC
  cloud_registration.cpp
  degeneracy.cpp
  dynamic_octree_map.cpp
  lidar_odometry.cpp
  lidar_params.cpp
  motion_model.cpp
  multi_metric_icp.cpp
  pca_features.cpp
  point_cloud_io.cpp
  scan_preprocessing.cpp)
target_include_directories(superodom_lidar_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(superodom_lidar_core PUBLIC superodom::sdk Eigen3::Eigen Ceres::ceres
  PRIVATE nlohmann_json::nlohmann_json ${PCL_LIBRARIES})
target_include_directories(superodom_lidar_core SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(superodom_lidar_core PRIVATE ${PCL_DEFINITIONS})
# Linked into the plugin module: keep its symbols hidden so the module exports only the entry.
set_target_properties(superodom_lidar_core PROPERTIES
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)

superodom_add_plugin(lidar SOURCES lidar_plugin.cpp LIBS superodom_lidar_core)

add_executable(superodom-lidar-align lidar_align_main.cpp)
target_link_libraries(superodom-lidar-align PRIVATE superodom_lidar_core CLI11::CLI11)
set_target_properties(superodom-lidar-align PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
install(TARGETS superodom-lidar-align RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
