#include "core/runtime/map_accumulator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

namespace superodom {

MapAccumulator::MapAccumulator(double voxel_m) : voxel_m_(voxel_m) {}

void MapAccumulator::add(const ProductRecord& p) {
  if (p.name != "registered_scan") return;
  std::lock_guard<std::mutex> lk(mu_);
  if (p.frame == "W") {
    insertLocked(p.xyz, p.intensity);
  } else if (p.frame == "B") {
    waiting_.push_back(p);
    placeLocked();
  }
}

void MapAccumulator::addKeyframe(const KeyframeRecord& k) {
  std::lock_guard<std::mutex> lk(mu_);
  recent_.push_back(k);
  if (recent_.size() > 2) recent_.erase(recent_.begin());
  placeLocked();
}

void MapAccumulator::placeLocked() {
  if (recent_.empty()) return;
  // Keyframes within this of a scan's stamp place it with their own pose (the estimator's
  // node snap is 0.5 ms).
  constexpr sod_time_ns kSnap = 1'000'000;
  const KeyframeRecord& newest = recent_.back();
  std::vector<ProductRecord> still;
  for (auto& scan : waiting_) {
    Eigen::Vector3d t_WB;
    Eigen::Quaterniond q_WB;
    if (std::llabs(scan.t - newest.state.t) <= kSnap) {
      t_WB = newest.state.p_W;
      q_WB = newest.state.q_WB;
    } else if (scan.t > newest.state.t) {
      still.push_back(std::move(scan));  // its keyframes are still in the window
      continue;
    } else if (recent_.size() == 2 && scan.t >= recent_[0].state.t) {
      const NavState& a = recent_[0].state;
      const NavState& b = newest.state;
      const double s = static_cast<double>(scan.t - a.t) / static_cast<double>(b.t - a.t);
      t_WB = (1.0 - s) * a.p_W + s * b.p_W;
      q_WB = a.q_WB.slerp(s, b.q_WB);
    } else {
      ++dropped_;  // older than every keyframe we still know: nothing brackets it
      continue;
    }
    const Eigen::Matrix3f R = q_WB.toRotationMatrix().cast<float>();
    const Eigen::Vector3f t = t_WB.cast<float>();
    std::vector<float> xyz(scan.xyz.size());
    for (size_t i = 0; i + 2 < scan.xyz.size(); i += 3) {
      const Eigen::Vector3f p = R * Eigen::Vector3f(scan.xyz[i], scan.xyz[i + 1], scan.xyz[i + 2]) + t;
      xyz[i] = p.x();
      xyz[i + 1] = p.y();
      xyz[i + 2] = p.z();
    }
    insertLocked(xyz, scan.intensity);
  }
  waiting_ = std::move(still);
}

void MapAccumulator::insertLocked(const std::vector<float>& xyz_W,
                                  const std::vector<float>& intensity) {
  const size_t n = xyz_W.size() / 3;
  const bool have_intensity = intensity.size() == n;
  ++scans_;
  for (size_t i = 0; i < n; ++i) {
    std::array<int32_t, 3> key;
    bool ok = true;
    for (int a = 0; a < 3; ++a) {
      const double c = std::floor(static_cast<double>(xyz_W[3 * i + a]) / voxel_m_);
      // Points beyond +-2^31 voxels (kilometres of divergence) cannot be keyed: skip them.
      if (!(std::abs(c) < 2.0e9)) ok = false;
      key[a] = static_cast<int32_t>(c);
    }
    if (!ok) continue;
    Cell& cell = cells_[key];
    for (int a = 0; a < 3; ++a) cell.sum[a] += xyz_W[3 * i + a];
    if (have_intensity) cell.intensity += intensity[i];
    ++cell.count;
  }
}

uint64_t MapAccumulator::scansUnplaced() const {
  std::lock_guard<std::mutex> lk(mu_);
  return dropped_ + waiting_.size();
}

size_t MapAccumulator::size() const {
  std::lock_guard<std::mutex> lk(mu_);
  return cells_.size();
}

uint64_t MapAccumulator::scans() const {
  std::lock_guard<std::mutex> lk(mu_);
  return scans_;
}

std::string MapAccumulator::pcd() const {
  std::lock_guard<std::mutex> lk(mu_);
  std::vector<const std::pair<const std::array<int32_t, 3>, Cell>*> order;
  order.reserve(cells_.size());
  for (const auto& kv : cells_) order.push_back(&kv);
  std::sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->first < b->first; });
  std::string s;
  s += "# .PCD v0.7 - superodom map: registered scans in W, one centroid per " +
       std::to_string(voxel_m_) + " m voxel\n";
  s += "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n";
  s += "WIDTH " + std::to_string(order.size()) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n";
  s += "POINTS " + std::to_string(order.size()) + "\nDATA ascii\n";
  char buf[96];
  for (const auto* kv : order) {
    const Cell& c = kv->second;
    const double n = static_cast<double>(c.count);
    std::snprintf(buf, sizeof(buf), "%.4f %.4f %.4f %.3f\n", c.sum[0] / n, c.sum[1] / n,
                  c.sum[2] / n, c.intensity / n);
    s += buf;
  }
  return s;
}

}  // namespace superodom
