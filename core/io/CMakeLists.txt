add_library(superodom_io STATIC measurement.cpp)
target_include_directories(superodom_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(superodom_io PUBLIC superodom::sdk)
