# Debian's ROS 1 client library (roscpp 1.15) with tf2_ros and topic_tools, and the message
# headers the live node uses (nav_msgs, sensor_msgs, geometry_msgs, diagnostic_msgs, tf2_msgs,
# rosgraph_msgs). The libraries come from their pkg-config files (the Debian packages ship no
# CMake configs outside catkin). Defines the IMPORTED INTERFACE target Roscpp::Roscpp.
find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(_ROSCPP QUIET roscpp tf2_ros topic_tools)
endif()
set(_roscpp_headers nav_msgs/Odometry.h nav_msgs/Path.h sensor_msgs/Imu.h sensor_msgs/PointCloud2.h
    diagnostic_msgs/DiagnosticArray.h tf2_msgs/TFMessage.h rosgraph_msgs/Clock.h
    geometry_msgs/TwistStamped.h topic_tools/shape_shifter.h tf2_ros/transform_broadcaster.h)
set(Roscpp_MISSING "")
foreach(_h ${_roscpp_headers})
  string(MAKE_C_IDENTIFIER ${_h} _hid)
  find_path(Roscpp_${_hid}_DIR ${_h})
  if(NOT Roscpp_${_hid}_DIR)
    list(APPEND Roscpp_MISSING ${_h})
  endif()
endforeach()
find_path(Roscpp_INCLUDE_DIR ros/ros.h)
if(NOT _ROSCPP_FOUND)
  list(APPEND Roscpp_MISSING "pkg-config modules roscpp tf2_ros topic_tools")
endif()
if(Roscpp_MISSING)
  set(_roscpp_ok "")
else()
  set(_roscpp_ok TRUE)
endif()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(Roscpp
  REQUIRED_VARS Roscpp_INCLUDE_DIR _roscpp_ok
  REASON_FAILURE_MESSAGE "missing: ${Roscpp_MISSING} (run scripts/install_deps.sh)")
if(Roscpp_FOUND AND NOT TARGET Roscpp::Roscpp)
  set(_libs "")
  foreach(_l ${_ROSCPP_LIBRARIES})
    find_library(Roscpp_${_l}_LIBRARY ${_l} HINTS ${_ROSCPP_LIBRARY_DIRS})
    if(Roscpp_${_l}_LIBRARY)
      list(APPEND _libs ${Roscpp_${_l}_LIBRARY})
    else()
      list(APPEND _libs ${_l})
    endif()
  endforeach()
  add_library(Roscpp::Roscpp INTERFACE IMPORTED)
  set_target_properties(Roscpp::Roscpp PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${Roscpp_INCLUDE_DIR};${_ROSCPP_INCLUDE_DIRS}"
    INTERFACE_COMPILE_OPTIONS "${_ROSCPP_CFLAGS_OTHER}"
    INTERFACE_LINK_LIBRARIES "${_libs}")
endif()
