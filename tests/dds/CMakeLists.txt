if(NOT TARGET superodom_dds)
  return()
endif()
find_package(SQLite3 REQUIRED)
# The ROS 2 wire format of core/dds against bytes real ROS 2 tooling wrote, and a loopback
# publish/subscribe between two participants in a domain of the test's own.
superodom_add_test(test_dds_wire SOURCES test_dds_wire.cpp
  LIBS superodom_dds SQLite::SQLite3 RosbagStorage::RosbagStorage TIMEOUT 120)
