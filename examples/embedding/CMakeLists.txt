# A program that embeds superodom (the runtime library), built out of tree against an installed
# superodom:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=/path/to/superodom/prefix && cmake --build build
cmake_minimum_required(VERSION 3.16)
project(superodom_embedding_example CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(superodom 0.1 REQUIRED COMPONENTS runtime)

add_executable(husky_csv_odometry husky_csv_odometry.cpp)
target_link_libraries(husky_csv_odometry PRIVATE superodom::runtime)
target_compile_options(husky_csv_odometry PRIVATE -Wall -Wextra)
install(TARGETS husky_csv_odometry RUNTIME DESTINATION bin)
