#include "depth_map.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace superodom::visual {

bool LidarDepthMap::addSweep(const sod_point_cloud& c, const Eigen::Isometry3d& T_B_L,
                             const PoseAt& pose_at) {
  if (!p_.enabled || c.num_points == 0 || !c.xyz) return false;
  // Time span of the sweep's points [ns].
  int64_t lo = 0, hi = 0;
  if (c.time_offset) {
    for (uint32_t i = 0; i < c.num_points; ++i) {
      lo = std::min(lo, c.time_offset[i]);
      hi = std::max(hi, c.time_offset[i]);
    }
  }
  // Pose samples T_Bs_B(t) across the sweep, relative to the sweep stamp (deskewing: every point
  // goes from B at its firing time into B at the stamp). Linear in translation, slerp in
  // rotation between samples deskew_step_s apart.
  const auto ref = pose_at(c.t);
  if (!ref) return false;
  const Eigen::Isometry3d T_Bs_W = ref->inverse();
  const int64_t step = std::max<int64_t>(1, static_cast<int64_t>(p_.deskew_step_s * 1e9));
  const int n = static_cast<int>((hi - lo) / step) + 2;
  std::vector<Eigen::Vector3d> ts(n);
  std::vector<Eigen::Quaterniond> qs(n);
  for (int k = 0; k < n; ++k) {
    const auto T = pose_at(c.t + lo + k * step);
    if (!T) return false;
    const Eigen::Isometry3d T_Bs_Bk = T_Bs_W * *T;
    ts[k] = T_Bs_Bk.translation();
    qs[k] = Eigen::Quaterniond(T_Bs_Bk.linear());
  }
  Sweep s;
  s.t = c.t;
  s.p_B.reserve(c.num_points);
  const Eigen::Matrix3d R_BL = T_B_L.linear();
  const Eigen::Vector3d t_BL = T_B_L.translation();
  for (uint32_t i = 0; i < c.num_points; ++i) {
    const Eigen::Vector3d p_L(c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2]);
    if (!p_L.allFinite()) continue;
    const double r = p_L.norm();
    if (r < p_.min_depth || r > p_.max_depth) continue;
    const Eigen::Vector3d p_B = R_BL * p_L + t_BL;  // B at the point's firing time
    Eigen::Vector3d p_Bs = p_B;
    if (c.time_offset) {
      const double u = static_cast<double>(c.time_offset[i] - lo) / static_cast<double>(step);
      const int k = std::clamp(static_cast<int>(u), 0, n - 2);
      const double a = std::clamp(u - k, 0.0, 1.0);
      const Eigen::Quaterniond q = qs[k].slerp(a, qs[k + 1]);
      p_Bs = q * p_B + (1 - a) * ts[k] + a * ts[k + 1];
    }
    s.p_B.push_back(p_Bs.cast<float>());
  }
  if (s.p_B.empty()) return false;
  sweeps_.push_back(std::move(s));
  while (static_cast<int>(sweeps_.size()) > p_.keep_sweeps) sweeps_.pop_front();
  return true;
}

int LidarDepthMap::prepare(sod_time_ns t, const Eigen::Isometry3d& T_B_C, double focal_px,
                           const PoseAt& pose_at) {
  projected_.clear();
  start_.clear();
  if (!p_.enabled || sweeps_.empty()) return 0;
  const auto T_W_Bt = pose_at(t);
  if (!T_W_Bt) return 0;
  focal_ = focal_px;
  cell_ = std::max(1.0, p_.search_radius_px);
  side_ = static_cast<int>(std::ceil(2 * kMaxTan * focal_ / cell_));
  const Eigen::Isometry3d T_C_Bt = T_B_C.inverse();
  for (const auto& s : sweeps_) {
    const auto T_W_Bs = pose_at(s.t);
    if (!T_W_Bs) continue;
    const Eigen::Isometry3f T_C_Bs = (T_C_Bt * T_W_Bt->inverse() * *T_W_Bs).cast<float>();
    for (const auto& p : s.p_B) {
      const Eigen::Vector3f p_C = T_C_Bs * p;
      if (p_C.z() < p_.min_depth || p_C.z() > p_.max_depth) continue;
      const float iz = 1.0f / p_C.z();
      const Eigen::Vector2f m(p_C.x() * iz, p_C.y() * iz);
      if (std::abs(m.x()) >= kMaxTan || std::abs(m.y()) >= kMaxTan) continue;
      projected_.push_back({static_cast<float>(focal_) * m, p_C});
    }
  }
  // Counting sort by cell.
  const int cells = side_ * side_;
  start_.assign(cells + 1, 0);
  cell_of_.resize(projected_.size());
  const double half = kMaxTan * focal_;
  for (size_t i = 0; i < projected_.size(); ++i) {
    const int cx =
        std::clamp(static_cast<int>((projected_[i].uv.x() + half) / cell_), 0, side_ - 1);
    const int cy =
        std::clamp(static_cast<int>((projected_[i].uv.y() + half) / cell_), 0, side_ - 1);
    cell_of_[i] = cy * side_ + cx;
    ++start_[cell_of_[i] + 1];
  }
  for (int c = 0; c < cells; ++c) start_[c + 1] += start_[c];
  scratch_.resize(projected_.size());
  std::vector<int> fill(start_.begin(), start_.end() - 1);
  for (size_t i = 0; i < projected_.size(); ++i) scratch_[fill[cell_of_[i]]++] = projected_[i];
  projected_.swap(scratch_);
  return static_cast<int>(projected_.size());
}

std::optional<FeatureDepth> LidarDepthMap::depthOf(const Eigen::Vector2d& m) const {
  if (start_.empty() || projected_.empty()) return std::nullopt;
  if (std::abs(m.x()) >= kMaxTan || std::abs(m.y()) >= kMaxTan) return std::nullopt;
  const Eigen::Vector2f uv = (focal_ * m).cast<float>();
  const double half = kMaxTan * focal_;
  const int cx = static_cast<int>((uv.x() + half) / cell_),
            cy = static_cast<int>((uv.y() + half) / cell_);
  const float r2max = static_cast<float>(p_.search_radius_px * p_.search_radius_px);
  // The nearest max_points projected points within the search radius.
  struct Near {
    float d2;
    const Projected* p;
  };
  Near best[16];
  const int kmax = std::clamp(p_.max_points, 3, 16);
  int nb = 0;
  for (int y = std::max(0, cy - 1); y <= std::min(side_ - 1, cy + 1); ++y) {
    for (int x = std::max(0, cx - 1); x <= std::min(side_ - 1, cx + 1); ++x) {
      const int c = y * side_ + x;
      for (int i = start_[c]; i < start_[c + 1]; ++i) {
        const float d2 = (projected_[i].uv - uv).squaredNorm();
        if (d2 > r2max) continue;
        if (nb < kmax) {
          best[nb++] = {d2, &projected_[i]};
        } else {
          int worst = 0;
          for (int k = 1; k < nb; ++k)
            if (best[k].d2 > best[worst].d2) worst = k;
          if (d2 < best[worst].d2) best[worst] = {d2, &projected_[i]};
        }
      }
    }
  }
  if (nb < p_.min_points) return std::nullopt;
  // Front surface only: points well behind the nearest one are occluded in the camera (the
  // LiDAR sees around edges the camera does not).
  float zmin = best[0].p->p_C.z();
  for (int k = 1; k < nb; ++k) zmin = std::min(zmin, best[k].p->p_C.z());
  const float zcut = zmin * static_cast<float>(1.0 + p_.front_gap);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  int n = 0;
  Eigen::Vector3d pts[16];
  for (int k = 0; k < nb; ++k) {
    if (best[k].p->p_C.z() > zcut) continue;
    pts[n] = best[k].p->p_C.cast<double>();
    c += pts[n++];
  }
  if (n < p_.min_points) return std::nullopt;
  c /= n;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (int k = 0; k < n; ++k) S += (pts[k] - c) * (pts[k] - c).transpose();
  S /= n;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
  // Eigenvalues ascending: the normal is the first eigenvector; a line (two small eigenvalues,
  // e.g. points of one scan ring) does not define a plane.
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
  const double plane_rms = std::sqrt(ev(0));
  if (plane_rms > p_.max_plane_rms) return std::nullopt;
  const double spread = std::sqrt(ev(1));  // extent across the plane's second axis [m]
  if (spread < 3 * std::max(plane_rms, p_.range_sigma)) return std::nullopt;
  const Eigen::Vector3d nrm = es.eigenvectors().col(0);
  const Eigen::Vector3d ray(m.x(), m.y(), 1.0);
  const double cos_inc = std::abs(nrm.dot(ray)) / ray.norm();
  if (cos_inc < p_.min_incidence_cos) return std::nullopt;
  const double z = nrm.dot(c) / nrm.dot(ray);  // ray z * (m, 1) meets the plane
  double zlo = pts[0].z(), zhi = pts[0].z();
  for (int k = 1; k < n; ++k) {
    zlo = std::min(zlo, pts[k].z());
    zhi = std::max(zhi, pts[k].z());
  }
  const double margin = 0.1 * (zhi - zlo) + p_.range_sigma;
  if (!(z > p_.min_depth && z < p_.max_depth) || z < zlo - margin || z > zhi + margin)
    return std::nullopt;
  // Uncertainty: range noise averaged over the plane's points and the plane's own misfit, both
  // stretched along the ray by the incidence, plus the relative error of the extrinsic, time
  // sync and predicted motion.
  const double s_plane =
      std::sqrt(p_.range_sigma * p_.range_sigma / n + plane_rms * plane_rms) / cos_inc;
  const double s_rel = p_.relative_sigma * z;
  FeatureDepth d;
  d.depth = z;
  d.sigma = std::sqrt(s_plane * s_plane + s_rel * s_rel);
  d.points = n;
  return d;
}

}  // namespace superodom::visual
