# README.md's hand-run commands ("Building by hand"), run as written against this build tree, so
# that a command the CLI no longer accepts, or one that needs a setting the README does not give,
# fails CI.
add_test(NAME readme_commands
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/readme_commands.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(readme_commands PROPERTIES LABELS "integration;docs" TIMEOUT 300)
# docs/results.md's generator: scripts/reproduce.sh euroc scanpair on a copy of the page.
add_test(NAME reproduce_page
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/reproduce_page.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(reproduce_page PROPERTIES LABELS "integration;docs" TIMEOUT 300)
