# build/bin/superodom_bench: every Google Benchmark of the project in one binary.
file(GLOB _bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(_bench_sources)
  add_executable(superodom_bench ${_bench_sources})
  target_link_libraries(superodom_bench PRIVATE superodom_core benchmark::benchmark_main)
  # rosbag_storage: bm_rosbag2.cpp recompresses a ROS 1 bag for the side-by-side reading.
  target_link_libraries(superodom_bench PRIVATE RosbagStorage::RosbagStorage)
  # Plugins' algorithm libraries (plugins/ is configured before bench/), for their benchmarks.
  foreach(_lib superodom_lidar_core superodom_visual_core)
    if(TARGET ${_lib})
      target_link_libraries(superodom_bench PRIVATE ${_lib})
    endif()
  endforeach()
  target_include_directories(superodom_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(superodom_bench PRIVATE SUPERODOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # PCL's KdTreeFLANN: the rebuilt-KD-tree baseline of bm_lidar_map.cpp (paper sec. IV-B-d).
  find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree)
  target_link_libraries(superodom_bench PRIVATE ${PCL_LIBRARIES})
  target_include_directories(superodom_bench SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_compile_definitions(superodom_bench PRIVATE ${PCL_DEFINITIONS})
endif()
