#include "core/io/point_cloud_decode.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace superodom {
namespace {

size_t datatypeSize(uint8_t dt) {
  switch (dt) {
    case 1:
    case 2:
      return 1;
    case 3:
    case 4:
      return 2;
    case 5:
    case 6:
    case 7:
      return 4;
    case 8:
      return 8;
    default:
      return 0;
  }
}

template <typename T>
T load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Reads one scalar of any PointField datatype as double (the host is little-endian).
double readAs(const uint8_t* p, uint8_t dt) {
  switch (dt) {
    case 1:
      return load<int8_t>(p);
    case 2:
      return load<uint8_t>(p);
    case 3:
      return load<int16_t>(p);
    case 4:
      return load<uint16_t>(p);
    case 5:
      return load<int32_t>(p);
    case 6:
      return load<uint32_t>(p);
    case 7:
      return load<float>(p);
    case 8:
      return load<double>(p);
    default:
      return 0.0;
  }
}

bool isInteger(uint8_t dt) { return dt >= 1 && dt <= 6; }

}  // namespace

bool decodePointCloud2(const PointCloud2View& in, PointCloudData& out, std::string& why) {
  out = PointCloudData{};
  if (in.is_bigendian) {
    why = "big-endian point data is not supported";
    return false;
  }
  const PointFieldLayout* fx = nullptr;
  const PointFieldLayout* fy = nullptr;
  const PointFieldLayout* fz = nullptr;
  const PointFieldLayout* fi = nullptr;
  const PointFieldLayout* fr = nullptr;
  const PointFieldLayout* ft = nullptr;
  int time_rank = 99;  // lower is preferred, see header
  for (const auto& f : in.fields) {
    const size_t sz = datatypeSize(f.datatype);
    if (sz == 0) {
      why = "field '" + f.name + "' has unknown datatype " + std::to_string(f.datatype);
      return false;
    }
    if (static_cast<uint64_t>(f.offset) + sz > in.point_step) {
      why = "field '" + f.name + "' at offset " + std::to_string(f.offset) +
            " does not fit in point_step " + std::to_string(in.point_step);
      return false;
    }
    if (f.name == "x")
      fx = &f;
    else if (f.name == "y")
      fy = &f;
    else if (f.name == "z")
      fz = &f;
    else if (f.name == "intensity")
      fi = &f;
    else if (f.name == "ring" && isInteger(f.datatype))
      fr = &f;
    else {
      const int rank = f.name == "time"          ? 0
                       : f.name == "t"           ? 1
                       : f.name == "offset_time" ? 2
                       : f.name == "timestamp"   ? 3
                                                 : 99;
      if (rank < time_rank) {
        time_rank = rank;
        ft = &f;
      }
    }
  }
  if (!fx || !fy || !fz) {
    why = "no x, y, z fields";
    return false;
  }
  // The fields read must each have their own bytes: a layout where y starts inside x (or two
  // fields named x) is a broken driver, not a cloud, and decoding it gave garbage coordinates.
  const PointFieldLayout* used[] = {fx, fy, fz, fi, fr, ft};
  for (const PointFieldLayout* a : used) {
    if (!a) continue;
    for (const auto& f : in.fields) {
      if (&f == a ||
          (f.name != a->name && std::find(std::begin(used), std::end(used), &f) == std::end(used)))
        continue;
      if (f.name == a->name) {
        why = "field '" + a->name + "' appears twice";
        return false;
      }
      const uint64_t a0 = a->offset, a1 = a0 + datatypeSize(a->datatype);
      const uint64_t b0 = f.offset, b1 = b0 + datatypeSize(f.datatype);
      if (a0 < b1 && b0 < a1) {
        why = "fields '" + a->name + "' (bytes " + std::to_string(a0) + ".." +
              std::to_string(a1 - 1) + ") and '" + f.name + "' (bytes " + std::to_string(b0) +
              ".." + std::to_string(b1 - 1) + ") overlap";
        return false;
      }
    }
  }
  const uint64_t n = static_cast<uint64_t>(in.width) * in.height;
  if (n > 0 &&
      (in.point_step == 0 ||
       static_cast<uint64_t>(in.row_step) < static_cast<uint64_t>(in.width) * in.point_step ||
       static_cast<uint64_t>(in.row_step) * in.height > in.data_size)) {
    why = "data size " + std::to_string(in.data_size) + " is too small for " +
          std::to_string(in.width) + "x" + std::to_string(in.height) + " points (point_step " +
          std::to_string(in.point_step) + ", row_step " + std::to_string(in.row_step) + ")";
    return false;
  }
  out.xyz.reserve(3 * n);
  if (fi) out.intensity.reserve(n);
  if (fr) out.ring.reserve(n);
  if (ft) out.time_offset.reserve(n);
  const double stamp_s = static_cast<double>(in.stamp) * 1e-9;
  for (uint32_t row = 0; row < in.height; ++row) {
    const uint8_t* rp = in.data + static_cast<size_t>(row) * in.row_step;
    for (uint32_t col = 0; col < in.width; ++col) {
      const uint8_t* p = rp + static_cast<size_t>(col) * in.point_step;
      const double x = readAs(p + fx->offset, fx->datatype);
      const double y = readAs(p + fy->offset, fy->datatype);
      const double z = readAs(p + fz->offset, fz->datatype);
      if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
      out.xyz.push_back(static_cast<float>(x));
      out.xyz.push_back(static_cast<float>(y));
      out.xyz.push_back(static_cast<float>(z));
      if (fi) out.intensity.push_back(static_cast<float>(readAs(p + fi->offset, fi->datatype)));
      if (fr) out.ring.push_back(static_cast<uint16_t>(readAs(p + fr->offset, fr->datatype)));
      if (ft) {
        const double v = readAs(p + ft->offset, ft->datatype);
        double offset_ns = 0.0;
        switch (time_rank) {
          case 0:  // seconds relative
            offset_ns = v * 1e9;
            break;
          case 1:
          case 2:  // nanoseconds relative
            offset_ns = v;
            break;
          default:  // seconds, absolute if epoch-sized
            offset_ns = (std::abs(v) > 1e6 ? v - stamp_s : v) * 1e9;
            break;
        }
        // A sweep lasts a fraction of a second; a time that is not a number or lies beyond
        // kMaxPointTimeOffsetNs is a corrupt field, not a deskewing hint (and would hold the
        // cloud back until the IMU reached it).
        if (!(std::abs(offset_ns) <= kMaxPointTimeOffsetNs)) {
          why = "point " + std::to_string(static_cast<uint64_t>(row) * in.width + col) +
                " has per-point time " + std::to_string(v) + " in field '" + ft->name + "' (" +
                (std::isfinite(offset_ns) ? std::to_string(offset_ns * 1e-9) + " s from the stamp"
                                          : std::string("not a number")) +
                "; expected within " + std::to_string(kMaxPointTimeOffsetNs / 1000000000) +
                " s of the stamp)";
          out = PointCloudData{};
          return false;
        }
        out.time_offset.push_back(std::llround(offset_ns));
      }
    }
  }
  return true;
}

}  // namespace superodom
