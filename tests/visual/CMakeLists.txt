# Visual plugin tests: algorithms linked from superodom_visual_core, the module through dlopen.
foreach(_t test_camera_model test_front_end)
  superodom_add_test(${_t} SOURCES ${_t}.cpp LIBS superodom_visual_core)
endforeach()
