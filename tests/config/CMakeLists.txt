# The SDK's JSON params reader on its own (header-only: SDK + nlohmann only, no core).
superodom_add_test(test_json_params
  SOURCES json_params_test.cpp
  LIBS superodom::sdk nlohmann_json::nlohmann_json)

# Deployment loader/validator, JSON document rules, and the JSON writer.
superodom_add_test(test_config
  SOURCES deployment_test.cpp json_document_test.cpp deployment_io_test.cpp
  LIBS superodom_config)
