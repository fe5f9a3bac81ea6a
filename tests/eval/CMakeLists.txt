find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
superodom_add_test(test_eval
  SOURCES trajectory_eval_test.cpp eval_command_test.cpp
  LIBS superodom_eval nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(test_eval SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Trajectories from bag topics; writes its own ROS 1 test bags through rosbag_storage.
superodom_add_test(test_eval_bag
  SOURCES bag_trajectory_test.cpp
  LIBS superodom_eval RosbagStorage::RosbagStorage nlohmann_json::nlohmann_json)

# RPE of `superodom eval` against tools/evo_rpe_reference.py (evo's RPE in numpy and scipy) for
# every pairing of evo_rpe, on evo's KITTI 00 and fr2_desk trajectories: 1e-6 relative.
add_test(NAME eval_evo_parity
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/evo_parity.py $<TARGET_FILE:superodom>
          ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/../shared/data)
set_tests_properties(eval_evo_parity PROPERTIES LABELS "integration;eval" TIMEOUT 600)
