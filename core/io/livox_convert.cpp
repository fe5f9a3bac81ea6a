#include "core/io/livox_convert.h"

#include <cmath>

namespace superodom {

bool fromLivoxCustomMsg(const LivoxCustomMsg& msg, Measurement& out, std::string& why) {
  out.kind = SOD_MEAS_POINT_CLOUD;
  out.t = msg.stamp;
  out.cloud = PointCloudData{};
  if (msg.point_num != msg.points.size()) {
    why = "point_num " + std::to_string(msg.point_num) + " differs from the " +
          std::to_string(msg.points.size()) + " points carried";
    return false;
  }
  // Offset of offset_time's origin from the stamp [ns]: timebase - stamp when both are on one
  // clock (the drivers stamp the header with timebase, up to the rounding of a double); a
  // timebase further than kSameClockNs from the stamp is on the LiDAR's own clock (no time
  // sync: seconds since power-on) and offset_time is taken from the stamp, as FAST-LIO does.
  constexpr int64_t kSameClockNs = 1000000000;
  const int64_t d = static_cast<int64_t>(msg.timebase) - msg.stamp;
  const int64_t base = msg.timebase == 0 || d > kSameClockNs || d < -kSameClockNs ? 0 : d;
  PointCloudData& c = out.cloud;
  const size_t n = msg.points.size();
  c.xyz.reserve(3 * n);
  c.time_offset.reserve(n);
  c.ring.reserve(n);
  c.intensity.reserve(n);
  for (const LivoxCustomPoint& p : msg.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    c.xyz.push_back(p.x);
    c.xyz.push_back(p.y);
    c.xyz.push_back(p.z);
    c.time_offset.push_back(base + static_cast<int64_t>(p.offset_time));
    c.ring.push_back(p.line);
    c.intensity.push_back(static_cast<float>(p.reflectivity));
  }
  return true;
}

}  // namespace superodom
