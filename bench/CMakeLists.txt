# build/bin/superodom_bench: every Google Benchmark of the project in one binary.
file(GLOB _bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(_bench_sources)
  add_executable(superodom_bench ${_bench_sources})
  target_link_libraries(superodom_bench PRIVATE superodom_core benchmark::benchmark_main)
  # Plugins' algorithm libraries (plugins/ is configured before bench/), for their benchmarks.
  foreach(_lib superodom_lidar_core superodom_visual_core)
    if(TARGET ${_lib})
      target_link_libraries(superodom_bench PRIVATE ${_lib})
    endif()
  endforeach()
  target_include_directories(superodom_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(superodom_bench PRIVATE SUPERODOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
