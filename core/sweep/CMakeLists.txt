# superodom_sweep: `superodom sweep` - a grid of deployments x inputs x seeds x parameter
# overrides, run as child processes of the superodom binary (locally with -j N, or as a Slurm job
# array), resumable, with results tables, a summary and plots (docs/sweep.md).
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(superodom_sweep STATIC
  sweep_spec.cpp
  process.cpp
  plan.cpp
  local_backend.cpp
  slurm_backend.cpp
  results.cpp
  sweep_plot.cpp
  sweep_command.cpp)
target_include_directories(superodom_sweep PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(superodom_sweep PRIVATE SUPERODOM_VERSION="${PROJECT_VERSION}")
target_link_libraries(superodom_sweep
  PUBLIC superodom_config nlohmann_json::nlohmann_json
  PRIVATE superodom_io superodom_sim superodom_eval ${OpenCV_LIBS})
