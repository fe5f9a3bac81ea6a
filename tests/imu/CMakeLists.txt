superodom_add_test(test_imu
  SOURCES test_so3.cpp test_preintegration.cpp test_imu_propagator.cpp test_static_initializer.cpp
  LIBS superodom_imu)
