superodom_add_test(test_graph
  SOURCES test_factors.cpp test_sliding_window.cpp test_nees.cpp
  LIBS superodom_graph)
# Real IMU data (shared/data/euroc_v1_01_micro_kimera + openvins_euroc_groundtruth); ~3 s.
superodom_add_test(test_graph_euroc
  SOURCES test_euroc.cpp
  LIBS superodom_graph)
