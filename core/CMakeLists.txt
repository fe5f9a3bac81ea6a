# core/: the IMU-centric estimator, plugin host, deployment config, data sources, CLI.
# Each module is a static library superodom_<module> in its own folder; includes are written
# from the repository root ("core/imu/preintegration.h").
superodom_add_subdirectories()

# Umbrella target for everything that links the whole core (CLI, benchmarks, integration tests).
add_library(superodom_core INTERFACE)
foreach(_m config io ros2 imu graph host eval sim estimator pipeline)
  if(TARGET superodom_${_m})
    target_link_libraries(superodom_core INTERFACE superodom_${_m})
  endif()
endforeach()
