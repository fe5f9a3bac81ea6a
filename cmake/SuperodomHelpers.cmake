# superodom_add_plugin(<name> SOURCES ... [LIBS ...] [TEST_ONLY])
#   A run-time loaded plugin: a MODULE library named superodom_<NAME>.so placed in the plugin
#   directory of the build tree and installed beside the CLI. Hidden visibility: only the entry
#   symbol (SOD_EXPORT) is exported. Plugins link the SDK only, never core.
function(superodom_add_plugin NAME)
  cmake_parse_arguments(P "TEST_ONLY" "" "SOURCES;LIBS" ${ARGN})
  set(target superodom_plugin_${NAME})
  add_library(${target} MODULE ${P_SOURCES})
  target_link_libraries(${target} PRIVATE superodom::sdk ${P_LIBS})
  set_target_properties(${target} PROPERTIES
    OUTPUT_NAME superodom_${NAME}
    PREFIX "lib"
    CXX_VISIBILITY_PRESET hidden
    C_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  if(P_TEST_ONLY)
    set_target_properties(${target} PROPERTIES
      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib/superodom/test_plugins)
  else()
    set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${SUPERODOM_PLUGIN_OUTPUT_DIR})
    install(TARGETS ${target} LIBRARY DESTINATION ${SUPERODOM_PLUGIN_SUBDIR})
  endif()
endfunction()

# superodom_add_test(<name> SOURCES ... [LIBS ...] [LABELS ...] [TIMEOUT s])
#   A GoogleTest executable registered with ctest. Tests run from the source tree root so that
#   ../shared/data and configs/ resolve the same way as for a user; SUPERODOM_SOURCE_DIR and
#   SUPERODOM_BINARY_DIR are set in their environment.
function(superodom_add_test NAME)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${NAME} ${T_SOURCES})
  target_link_libraries(${NAME} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  set_target_properties(${NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_compile_definitions(${NAME} PRIVATE
    SUPERODOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SUPERODOM_BINARY_DIR="${CMAKE_BINARY_DIR}")
  include(GoogleTest)
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  if(NOT T_LABELS)
    set(T_LABELS unit)
  endif()
  gtest_discover_tests(${NAME}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PROPERTIES TIMEOUT ${T_TIMEOUT}
    DISCOVERY_TIMEOUT 60)
  # List-valued properties are set after discovery, on the discovered tests (${NAME}_TESTS):
  # gtest_discover_tests splits its PROPERTIES at every semicolon, so a second label or a second
  # environment entry would be read as a property name. The labels are the kind (unit,
  # integration, long) and the area, the test's directory under tests/ (`ctest -L lidar`).
  get_filename_component(_area ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  set(_props "${CMAKE_CURRENT_BINARY_DIR}/${NAME}_properties.cmake")
  file(WRITE ${_props}
    "if(${NAME}_TESTS)\n"
    "  set_tests_properties(\${${NAME}_TESTS} PROPERTIES LABELS \"${T_LABELS};${_area}\"\n"
    "    ENVIRONMENT \"SUPERODOM_SOURCE_DIR=${PROJECT_SOURCE_DIR};SUPERODOM_BINARY_DIR=${CMAKE_BINARY_DIR}\")\n"
    "endif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${_props})
endfunction()

# Adds every subdirectory of the current directory that has a CMakeLists.txt, in sorted order.
macro(superodom_add_subdirectories)
  file(GLOB _children RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*)
  list(SORT _children)
  foreach(_child ${_children})
    if(IS_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/${_child} AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${_child}/CMakeLists.txt)
      add_subdirectory(${_child})
    endif()
  endforeach()
endmacro()
