# The "wheel" odometry plugin (libsuperodom_wheel.so). Includes sdk/ and its own folder only.
superodom_add_plugin(wheel
  SOURCES wheel_plugin.cpp wheel_odometry.cpp slip_detector.cpp
  LIBS Eigen3::Eigen nlohmann_json::nlohmann_json)
target_include_directories(superodom_plugin_wheel PRIVATE ${PROJECT_SOURCE_DIR})
