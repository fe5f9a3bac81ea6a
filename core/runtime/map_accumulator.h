// map.pcd (deployment output.write_map): the plugins' "registered_scan" products gathered on a
// voxel grid in W. A scan in B (the LiDAR plugin's) waits until the keyframes around its stamp
// have left the window and is placed with their final, smoothed pose (interpolated between the
// two keyframes that bracket it; the LiDAR's factors put a node at every sweep's stamp, so it
// is normally one keyframe's pose exactly). A scan in W is placed as it is. Each voxel keeps the
// centroid of every point that fell into it, so memory is bounded by the mapped volume.
#pragma once

#include "core/runtime/pipeline.h"

#include <array>
#include <cstdint>
#include <mutex>
#include <string>
#include <unordered_map>

namespace superodom {

class MapAccumulator {
 public:
  explicit MapAccumulator(double voxel_m);
  // Adds a registered scan (others are ignored). Thread-safe (products arrive from plugin
  // worker threads in real-time mode).
  void add(const ProductRecord& product);
  // A keyframe as it left the window, in time order: places the scans it resolves.
  void addKeyframe(const KeyframeRecord& keyframe);
  size_t size() const;
  uint64_t scans() const;            // scans placed into the map
  uint64_t scansUnplaced() const;    // B-frame scans no keyframe pair brackets (so far)
  // The map as an ASCII PCD v0.7 file (x y z intensity), voxels in key order.
  std::string pcd() const;

 private:
  struct Cell {
    double sum[3] = {0, 0, 0};
    double intensity = 0;
    uint64_t count = 0;
  };
  struct KeyHash {
    size_t operator()(const std::array<int32_t, 3>& k) const {
      // The usual spatial-hash primes (Teschner et al. 2003).
      return static_cast<size_t>(static_cast<uint64_t>(k[0]) * 73856093u ^
                                 static_cast<uint64_t>(k[1]) * 19349669u ^
                                 static_cast<uint64_t>(k[2]) * 83492791u);
    }
  };
  void insertLocked(const std::vector<float>& xyz_W, const std::vector<float>& intensity);
  void placeLocked();

  double voxel_m_;
  std::vector<ProductRecord> waiting_;  // B-frame scans, in arrival order
  std::vector<KeyframeRecord> recent_;  // the last two keyframes
  uint64_t dropped_ = 0;
  mutable std::mutex mu_;
  std::unordered_map<std::array<int32_t, 3>, Cell, KeyHash> cells_;
  uint64_t scans_ = 0;
};

}  // namespace superodom
