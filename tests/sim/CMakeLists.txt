# Simulator tests: trajectory derivatives, IMU, ray casting, LiDAR, camera, runs and bags.
if(TARGET superodom_sim)
  superodom_add_test(test_sim_trajectory SOURCES test_trajectory.cpp LIBS superodom_sim)
  superodom_add_test(test_sim_imu SOURCES test_imu.cpp LIBS superodom_sim)
  superodom_add_test(test_sim_world SOURCES test_world.cpp LIBS superodom_sim)
  superodom_add_test(test_sim_lidar SOURCES test_lidar.cpp LIBS superodom_sim)
  superodom_add_test(test_sim_camera SOURCES test_camera.cpp LIBS superodom_sim)
  superodom_add_test(test_sim_run SOURCES test_run.cpp
    LIBS superodom_sim RosbagStorage::RosbagStorage)
  # The IMU-only bound on the corridor axis (issue #5's 60 s target), ten 60 s IMU simulations.
  superodom_add_test(test_corridor_drift_bound SOURCES test_corridor_drift_bound.cpp
    LIBS superodom_sim superodom_eval)
endif()

# The same bags through an independent reader: Debian's python3-rosbag.
add_test(NAME simulated_bags_open_in_python_rosbag
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_bag_with_python_rosbag.py
          $<TARGET_FILE:superodom> ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(simulated_bags_open_in_python_rosbag PROPERTIES LABELS "integration;sim" TIMEOUT 600)

# The opt-in wheel slip stretch (--wheel-slip): parsing, and only the wheels change.
if(TARGET superodom_sim)
  superodom_add_test(test_sim_wheel_slip SOURCES test_wheel_slip.cpp LIBS superodom_sim)
endif()
