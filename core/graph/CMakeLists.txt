# superodom_graph: Ceres factors of the IMU-centric factor graph and the sliding window with
# marginalisation (paper Sec. IV-A).
add_library(superodom_graph STATIC
  pose_manifold.cpp
  imu_factor.cpp
  relative_pose_factor.cpp
  absolute_position_factor.cpp
  absolute_pose_factor.cpp
  gauge_anchor_factor.cpp
  body_velocity_factor.cpp
  marginalization_factor.cpp
  sliding_window.cpp)
target_include_directories(superodom_graph PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_graph PUBLIC superodom_imu Ceres::ceres)
