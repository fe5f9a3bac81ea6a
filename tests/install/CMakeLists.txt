# The SDK as a third party sees it: install superodom into a temporary prefix, build
# examples/third_party_plugin against the installed SDK with find_package(superodom_sdk), and
# have the installed CLI list, check and run the plugin.
add_test(NAME third_party_plugin_against_installed_sdk
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/third_party_plugin.sh
          ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(third_party_plugin_against_installed_sdk PROPERTIES
  LABELS "integration;install" TIMEOUT 600 RUN_SERIAL TRUE)

# The embedding API as a third party sees it (examples/embedding).
add_test(NAME embedding_example_against_installed_runtime
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/embedding_example.sh
          ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/../shared/data)
set_tests_properties(embedding_example_against_installed_runtime PROPERTIES
  LABELS "integration;install" TIMEOUT 900 RUN_SERIAL TRUE)
