// Decoding of sensor_msgs/PointCloud2 payloads into PointCloudData, independent of the ROS
// headers so that every field layout can be tested directly. Recognised fields (any order,
// offset and point_step; little-endian):
//   x, y, z (float32/float64) [m]; intensity (any numeric type);
//   ring (any integer type: Velodyne uint16, Ouster uint8/uint16);
//   per-point time, in order of preference:
//     time        float32 seconds relative to the stamp (Velodyne),
//     t           uint32 nanoseconds relative to the stamp (Ouster),
//     offset_time uint32 nanoseconds relative to the stamp (Livox),
//     timestamp   float64 seconds, absolute (Livox/Hesai) when > 1e6 s, else relative.
// Points with a non-finite coordinate are dropped. A cloud is refused (false, with the reason)
// when two of the fields it reads overlap or share a name, or when a per-point time is not a
// number or lies more than kMaxPointTimeOffsetNs from the stamp.
#pragma once

#include <superodom/plugin_abi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/io/measurement.h"

namespace superodom {

// Mirrors sensor_msgs/PointField (datatype codes 1..8 = INT8, UINT8, INT16, UINT16, INT32,
// UINT32, FLOAT32, FLOAT64).
struct PointFieldLayout {
  std::string name;
  uint32_t offset = 0;
  uint8_t datatype = 0;
  uint32_t count = 1;
};

struct PointCloud2View {
  uint32_t width = 0, height = 0, point_step = 0, row_step = 0;
  bool is_bigendian = false;
  std::vector<PointFieldLayout> fields;
  const uint8_t* data = nullptr;
  size_t data_size = 0;
  sod_time_ns stamp = 0;  // header.stamp [ns], to turn absolute point times into offsets
};

// Largest |per-point time - stamp| [ns]: ten sweeps of the slowest spinning LiDARs (1 Hz).
constexpr double kMaxPointTimeOffsetNs = 10e9;

// Decodes into `out`. Returns false with a reason in `why` for an unusable layout (missing x/y/z,
// a field beyond point_step, too little data, big-endian data, unknown datatype).
bool decodePointCloud2(const PointCloud2View& in, PointCloudData& out, std::string& why);

}  // namespace superodom
