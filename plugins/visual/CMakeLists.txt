# plugins/visual: visual-inertial odometry (Super Odometry sec. IV-C).
#   superodom_visual_core    static library with the algorithms: camera models, KLT front end,
#                            LiDAR depth map, degradation monitor, sliding-window back end (Ceres),
#                            the odometry pipeline. Includes sdk/ only, never core/.
#   superodom_plugin_visual  the run-time plugin module libsuperodom_visual.so (C ABI).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs video calib3d)

file(GLOB _visual_core_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM _visual_core_sources ${CMAKE_CURRENT_SOURCE_DIR}/visual_plugin.cpp)
add_library(superodom_visual_core STATIC ${_visual_core_sources})
target_include_directories(superodom_visual_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(superodom_visual_core PUBLIC superodom::sdk Eigen3::Eigen Ceres::ceres
  nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(superodom_visual_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
set_target_properties(superodom_visual_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

superodom_add_plugin(visual SOURCES visual_plugin.cpp LIBS superodom_visual_core)
