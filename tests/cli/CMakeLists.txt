superodom_add_test(test_cli SOURCES test_cli.cpp LIBS superodom::sdk LABELS integration)
add_dependencies(test_cli superodom superodom_plugin_zupt superodom_plugin_wrong_abi
  superodom_plugin_bad_factor)

superodom_add_test(test_husky SOURCES test_husky.cpp LIBS superodom_io nlohmann_json::nlohmann_json LABELS long)
add_dependencies(test_husky superodom superodom_plugin_wheel superodom_plugin_gps)

superodom_add_test(test_hardening SOURCES test_hardening.cpp
  LIBS superodom::sdk nlohmann_json::nlohmann_json LABELS integration)
add_dependencies(test_hardening superodom superodom_plugin_zupt
  superodom_plugin_unterminated_text)
