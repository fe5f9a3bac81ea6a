# Wheel plugin tests: its maths linked from source, and the built module through the C ABI.
superodom_add_test(test_wheel_math
  SOURCES test_wheel_math.cpp
          ${PROJECT_SOURCE_DIR}/plugins/wheel/wheel_odometry.cpp
          ${PROJECT_SOURCE_DIR}/plugins/wheel/slip_detector.cpp
  LIBS Eigen3::Eigen superodom::sdk)
target_include_directories(test_wheel_math PRIVATE ${PROJECT_SOURCE_DIR})

# The slip detector's IMU prediction from the state at t0 and the preintegrated delta.
superodom_add_test(test_wheel_imu_prediction
  SOURCES test_wheel_imu_prediction.cpp ${PROJECT_SOURCE_DIR}/plugins/wheel/slip_detector.cpp
  LIBS Eigen3::Eigen superodom::sdk)
target_include_directories(test_wheel_imu_prediction PRIVATE ${PROJECT_SOURCE_DIR})

foreach(_t test_wheel_plugin test_wheel_husky_replay)
  superodom_add_test(${_t} SOURCES ${_t}.cpp LIBS Eigen3::Eigen superodom::sdk ${CMAKE_DL_LIBS})
  target_include_directories(${_t} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${_t} PRIVATE
    SUPERODOM_WHEEL_PLUGIN_PATH="$<TARGET_FILE:superodom_plugin_wheel>")
  add_dependencies(${_t} superodom_plugin_wheel)
endforeach()

# Slip on a simulated IMU + wheel drive through the CLI (simulate --wheel-slip, run, score).
if(TARGET superodom_eval)
  superodom_add_test(test_wheel_sim_slip SOURCES test_wheel_sim_slip.cpp
    LIBS superodom_eval nlohmann_json::nlohmann_json LABELS integration)
  add_dependencies(test_wheel_sim_slip superodom superodom_plugin_wheel)
endif()
