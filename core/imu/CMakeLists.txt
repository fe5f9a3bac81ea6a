# superodom_imu: SO(3) helpers, IMU preintegration, IMU-rate propagation, static initialiser.
# Uses the ImuNoise struct of core/config/deployment.h header-only (no link to superodom_config).
add_library(superodom_imu STATIC
  preintegration.cpp
  imu_propagator.cpp
  static_initializer.cpp)
target_include_directories(superodom_imu PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_imu PUBLIC Eigen3::Eigen)
