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
  // Offset of offset_time's origin from the stamp [ns].
  const int64_t base = msg.timebase == 0 ? 0 : static_cast<int64_t>(msg.timebase) - msg.stamp;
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
