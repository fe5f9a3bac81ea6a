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

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/visual_plugin.cpp)
  superodom_add_plugin(visual SOURCES visual_plugin.cpp LIBS superodom_visual_core)
endif()

# bench/CMakeLists.txt links only superodom_core; bench/bm_visual.cpp needs this library. The
# bench target is defined after plugins/, so link it once the whole project is configured.
function(_superodom_visual_link_bench)
  if(TARGET superodom_bench)
    target_link_libraries(superodom_bench PRIVATE superodom_visual_core)
  endif()
endfunction()
cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL _superodom_visual_link_bench)
