# An out-of-tree superodom plugin. Build it against an installed superodom:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=/path/to/superodom/prefix && cmake --build build
cmake_minimum_required(VERSION 3.16)
project(superodom_zupt_plugin CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(superodom_sdk 0.1 REQUIRED)

# superodom_add_plugin comes with the SDK package: a MODULE library libsuperodom_<name>.so with
# hidden visibility (only the entry symbol is exported).
superodom_add_plugin(zupt SOURCES zupt_plugin.cpp)
target_compile_options(superodom_plugin_zupt PRIVATE -Wall -Wextra)

install(TARGETS superodom_plugin_zupt LIBRARY DESTINATION lib/superodom/plugins)
