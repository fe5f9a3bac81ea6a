cmake_minimum_required(VERSION 3.16)
# C is enabled because PCL's CMake config (through VTK) needs it (docs: platform notes).
project(superodom VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

# Layout of the build tree mirrors the install tree, so the CLI finds in-tree plugins at
# <prefix>/lib/superodom/plugins relative to its own location (bin/../lib/superodom/plugins).
# Fixed "lib" (not the multiarch LIBDIR): the CLI looks in <exe>/../lib/superodom/plugins.
set(SUPERODOM_PLUGIN_SUBDIR lib/superodom/plugins)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(SUPERODOM_PLUGIN_OUTPUT_DIR ${CMAKE_BINARY_DIR}/${SUPERODOM_PLUGIN_SUBDIR})

option(SUPERODOM_BUILD_TESTS "Build the test suite" ON)
option(SUPERODOM_BUILD_BENCHMARKS "Build superodom_bench" ON)
option(SUPERODOM_BUILD_ROS1 "Build the live ROS 1 node (superodom ros; needs roscpp)" ON)
option(SUPERODOM_BUILD_DDS "Build ROS 2 on the wire through Cyclone DDS (core/dds; needs cyclonedds-dev, idlc)" ON)

add_compile_options(-Wall -Wextra)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.0 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Boost 1.71 REQUIRED COMPONENTS filesystem)
find_package(Threads REQUIRED)
find_package(RosbagStorage REQUIRED)
# The live node is an adapter over the embedding API (core/runtime): without it, only its
# ROS-free parts are built (SUPERODOM_ROS1_NODE off).
set(SUPERODOM_ROS1_NODE ${SUPERODOM_BUILD_ROS1})
if(SUPERODOM_BUILD_ROS1 AND NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/core/runtime/CMakeLists.txt)
  message(STATUS "superodom ros (core/ros1) not built: it needs the embedding API (core/runtime)")
  set(SUPERODOM_ROS1_NODE OFF)
endif()
if(SUPERODOM_ROS1_NODE)
  find_package(Roscpp REQUIRED)
endif()
if(SUPERODOM_BUILD_DDS)
  find_package(CycloneDDS 0.10 REQUIRED CONFIG)
endif()
# `superodom ros2` (core/ros2live): the live node over Cyclone DDS, on the live core both nodes
# share (core/live), which needs the embedding API and the ROS-free live bookkeeping.
set(SUPERODOM_ROS2_NODE OFF)
if(SUPERODOM_BUILD_DDS AND SUPERODOM_BUILD_ROS1 AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/core/runtime/CMakeLists.txt)
  set(SUPERODOM_ROS2_NODE ON)
endif()

include(SuperodomHelpers)

add_subdirectory(sdk)
add_subdirectory(core)
add_subdirectory(plugins)

if(SUPERODOM_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SUPERODOM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

install(DIRECTORY configs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/superodom/configs)
