# superodom_config: the deployment file (JSON) -> validated, typed structs (deployment.h).
add_library(superodom_config STATIC deployment.cpp deployment_io.cpp json_document.cpp
  text_file.cpp)
target_include_directories(superodom_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_config PUBLIC superodom::sdk Eigen3::Eigen
                                              nlohmann_json::nlohmann_json)
