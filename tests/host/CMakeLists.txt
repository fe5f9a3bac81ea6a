# Test-only plugins that prove the host's behaviour on bad plugins.
superodom_add_plugin(wrong_abi TEST_ONLY SOURCES plugins/wrong_abi_plugin.cpp)
superodom_add_plugin(throwing_create TEST_ONLY SOURCES plugins/throwing_create_plugin.cpp)
superodom_add_plugin(bad_factor TEST_ONLY SOURCES plugins/bad_factor_plugin.cpp)
superodom_add_plugin(unterminated_text TEST_ONLY SOURCES plugins/unterminated_text_plugin.c)
superodom_add_plugin(extreme_factor TEST_ONLY SOURCES plugins/extreme_factor_plugin.c)
# The example third-party plugin, built in-tree as well so the host tests can load it.
superodom_add_plugin(zupt TEST_ONLY SOURCES ${PROJECT_SOURCE_DIR}/examples/third_party_plugin/zupt_plugin.cpp)
add_library(superodom_not_a_plugin MODULE plugins/not_a_plugin.cpp)
set_target_properties(superodom_not_a_plugin PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib/superodom/test_plugins)

superodom_add_test(test_plugin_host SOURCES test_plugin_host.cpp
  LIBS superodom_host nlohmann_json::nlohmann_json)
add_dependencies(test_plugin_host superodom_plugin_wrong_abi superodom_plugin_throwing_create
  superodom_plugin_bad_factor superodom_plugin_unterminated_text superodom_plugin_extreme_factor
  superodom_plugin_zupt superodom_plugin_misbehaving
  superodom_not_a_plugin
  # plugin-check runs the plugin in a child process.
  superodom_plugin_process)
target_compile_definitions(test_plugin_host PRIVATE
  SUPERODOM_TEST_PLUGIN_DIR="${CMAKE_BINARY_DIR}/lib/superodom/test_plugins")
superodom_add_plugin(misbehaving TEST_ONLY SOURCES plugins/misbehaving_plugin.c)
