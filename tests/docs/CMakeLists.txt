# README.md's hand-run commands ("Building by hand"), run as written against this build tree, so
# that a command the CLI no longer accepts, or one that needs a setting the README does not give,
# fails CI.
add_test(NAME readme_commands
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/readme_commands.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(readme_commands PROPERTIES LABELS "integration;docs" TIMEOUT 300)
