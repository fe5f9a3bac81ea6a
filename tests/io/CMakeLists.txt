superodom_add_test(test_io_files
  SOURCES atomic_file_test.cpp trajectory_io_test.cpp
  LIBS superodom_io)
