# Debian's ROS1 rosbag_storage (1.15). Its headers include the ROS2-flavoured pluginlib, so the
# nested ROS2 include folders are needed (see docs/platform notes). Defines the IMPORTED
# INTERFACE target RosbagStorage::RosbagStorage.
find_path(RosbagStorage_INCLUDE_DIR rosbag/bag.h)
set(_rosbag_libs rosbag_storage roscpp_serialization rostime cpp_common roslz4 console_bridge
    boost_filesystem class_loader rcpputils rcutils ament_index_cpp)
set(RosbagStorage_LIBRARIES "")
foreach(_l ${_rosbag_libs})
  find_library(RosbagStorage_${_l}_LIBRARY ${_l})
  if(RosbagStorage_${_l}_LIBRARY)
    list(APPEND RosbagStorage_LIBRARIES ${RosbagStorage_${_l}_LIBRARY})
  else()
    set(RosbagStorage_MISSING ${RosbagStorage_MISSING} ${_l})
  endif()
endforeach()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(RosbagStorage
  REQUIRED_VARS RosbagStorage_INCLUDE_DIR RosbagStorage_LIBRARIES
  REASON_FAILURE_MESSAGE "missing libraries: ${RosbagStorage_MISSING} (run scripts/install_deps.sh)")
if(RosbagStorage_FOUND AND NOT TARGET RosbagStorage::RosbagStorage)
  add_library(RosbagStorage::RosbagStorage INTERFACE IMPORTED)
  set(_inc ${RosbagStorage_INCLUDE_DIR})
  foreach(_d pluginlib class_loader ament_index_cpp rcpputils rcutils)
    if(EXISTS ${RosbagStorage_INCLUDE_DIR}/${_d})
      list(APPEND _inc ${RosbagStorage_INCLUDE_DIR}/${_d})
    endif()
  endforeach()
  set_target_properties(RosbagStorage::RosbagStorage PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${_inc}"
    INTERFACE_LINK_LIBRARIES "${RosbagStorage_LIBRARIES}")
endif()
