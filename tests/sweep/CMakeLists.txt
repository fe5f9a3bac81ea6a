superodom_add_test(test_sweep_spec SOURCES sweep_spec_test.cpp results_test.cpp
  LIBS superodom_sweep nlohmann_json::nlohmann_json)

superodom_add_test(test_sweep_cli SOURCES sweep_cli_test.cpp
  LIBS nlohmann_json::nlohmann_json LABELS integration TIMEOUT 600)
add_dependencies(test_sweep_cli superodom superodom_plugin_lidar)


# A single-node Slurm cluster on localhost (munged, slurmctld, slurmd), started and stopped by
# the script itself: a 12-job sweep as a job array, collected and compared job for job with the
# local backend.
add_test(NAME sweep_slurm_single_node
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm_single_node.sh
          ${CMAKE_BINARY_DIR}/bin/superodom ${PROJECT_SOURCE_DIR})
set_tests_properties(sweep_slurm_single_node PROPERTIES
  LABELS "long;sweep" TIMEOUT 600 RUN_SERIAL TRUE)
