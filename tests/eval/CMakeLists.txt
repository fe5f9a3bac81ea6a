find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
superodom_add_test(test_eval
  SOURCES trajectory_eval_test.cpp eval_command_test.cpp
  LIBS superodom_eval nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(test_eval SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
