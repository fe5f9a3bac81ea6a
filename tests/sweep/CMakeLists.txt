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

# The sweep files the project's own tables come from (tools/*.json) stay valid sweep files: each
# expands to its grid with --dry-run (deployments found, inputs valid, no job run).
foreach(sweep_file table2 lidar_peer sweep_scaling)
  add_test(NAME sweep_file_${sweep_file}
    COMMAND ${CMAKE_BINARY_DIR}/bin/superodom sweep ${PROJECT_SOURCE_DIR}/tools/${sweep_file}.json
            --out ${CMAKE_CURRENT_BINARY_DIR}/dry_${sweep_file} --dry-run)
  set_tests_properties(sweep_file_${sweep_file} PROPERTIES LABELS "sweep;docs" TIMEOUT 60)
endforeach()
