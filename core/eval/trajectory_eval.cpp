#include "core/eval/trajectory_eval.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace superodom {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

void checkSameSize(const char* fn, size_t a, size_t b) {
  if (a != b) {
    throw std::invalid_argument(std::string(fn) + ": point sets differ in size (" +
                                std::to_string(a) + " vs " + std::to_string(b) + ")");
  }
}

Eigen::Vector3d mean(const std::vector<Eigen::Vector3d>& v) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const auto& p : v) m += p;
  return m / static_cast<double>(v.size());
}

double rotationAngleDeg(const Eigen::Quaterniond& q) {
  // 2*atan2(|v|, |w|) is accurate for small angles where acos(w) loses digits.
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())) * kRadToDeg;
}

}  // namespace

AlignmentMode parseAlignmentMode(const std::string& name) {
  if (name == "none") return AlignmentMode::kNone;
  if (name == "se3") return AlignmentMode::kSe3;
  if (name == "sim3") return AlignmentMode::kSim3;
  if (name == "posyaw") return AlignmentMode::kPosYaw;
  throw std::invalid_argument("unknown alignment '" + name +
                              "' (expected se3, sim3, posyaw or none)");
}

std::string alignmentModeName(AlignmentMode mode) {
  switch (mode) {
    case AlignmentMode::kNone:
      return "none";
    case AlignmentMode::kSe3:
      return "se3";
    case AlignmentMode::kSim3:
      return "sim3";
    case AlignmentMode::kPosYaw:
      return "posyaw";
  }
  return "?";
}

std::vector<std::pair<size_t, size_t>> associateByTime(const std::vector<StampedPose>& est,
                                                       const std::vector<StampedPose>& gt,
                                                       double max_time_diff_s) {
  const auto max_diff = static_cast<sod_time_ns>(std::llround(max_time_diff_s * 1e9));
  const bool est_is_base = est.size() <= gt.size();
  const auto& base = est_is_base ? est : gt;
  const auto& other = est_is_base ? gt : est;
  // Nearest neighbour in time needs `other` sorted; keep original indices.
  std::vector<size_t> order(other.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return other[a].t < other[b].t; });
  std::vector<std::pair<size_t, size_t>> pairs;
  for (size_t i = 0; i < base.size(); ++i) {
    const sod_time_ns t = base[i].t;
    auto it = std::lower_bound(order.begin(), order.end(), t,
                               [&](size_t k, sod_time_ns v) { return other[k].t < v; });
    size_t best = other.size();
    sod_time_ns best_diff = 0;
    if (it != order.end()) {
      best = *it;
      best_diff = other[*it].t - t;
    }
    if (it != order.begin()) {
      const size_t k = *(it - 1);
      const sod_time_ns d = t - other[k].t;
      if (best == other.size() || d <= best_diff) {
        best = k;
        best_diff = d;
      }
    }
    if (best == other.size() || best_diff > max_diff) continue;
    pairs.emplace_back(est_is_base ? i : best, est_is_base ? best : i);
  }
  return pairs;
}

Alignment alignUmeyama(const std::vector<Eigen::Vector3d>& est,
                       const std::vector<Eigen::Vector3d>& gt, bool with_scale) {
  checkSameSize("alignUmeyama", est.size(), gt.size());
  if (est.size() < 3) {
    throw std::invalid_argument("alignUmeyama: needs at least 3 point pairs, got " +
                                std::to_string(est.size()));
  }
  const double n = static_cast<double>(est.size());
  const Eigen::Vector3d mu_e = mean(est), mu_g = mean(gt);
  // Cross-covariance Sigma = 1/n sum (g - mu_g)(e - mu_e)^T (Umeyama eq. 38) and the variance of
  // the estimate (eq. 36).
  Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();
  double var_e = 0.0;
  for (size_t i = 0; i < est.size(); ++i) {
    const Eigen::Vector3d de = est[i] - mu_e;
    sigma += (gt[i] - mu_g) * de.transpose();
    var_e += de.squaredNorm();
  }
  sigma /= n;
  var_e /= n;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d d = svd.singularValues();
  // Rank < 2 means collinear (or coincident) points: rotation about that line is unobservable.
  if (!(d(1) > 1e-12 * std::max(1.0, d(0)))) {
    throw std::invalid_argument(
        "alignUmeyama: the points are collinear or coincident; rotation is not observable");
  }
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2, 2) = -1;  // eq. 43
  Alignment a;
  a.R = svd.matrixU() * S * svd.matrixV().transpose();            // eq. 40
  a.s = with_scale ? (d.asDiagonal() * S).trace() / var_e : 1.0;  // eq. 42
  a.t = mu_g - a.s * a.R * mu_e;                                  // eq. 41
  return a;
}

Alignment alignPositionYaw(const std::vector<Eigen::Vector3d>& est,
                           const std::vector<Eigen::Vector3d>& gt) {
  checkSameSize("alignPositionYaw", est.size(), gt.size());
  if (est.size() < 2) {
    throw std::invalid_argument("alignPositionYaw: needs at least 2 point pairs, got " +
                                std::to_string(est.size()));
  }
  const Eigen::Vector3d mu_e = mean(est), mu_g = mean(gt);
  // Maximise sum g_c^T Rz(yaw) e_c: only the horizontal parts depend on yaw, giving
  // yaw = atan2(sum (e_x g_y - e_y g_x), sum (e_x g_x + e_y g_y)).
  double sin_sum = 0.0, cos_sum = 0.0;
  for (size_t i = 0; i < est.size(); ++i) {
    const Eigen::Vector3d e = est[i] - mu_e, g = gt[i] - mu_g;
    sin_sum += e.x() * g.y() - e.y() * g.x();
    cos_sum += e.x() * g.x() + e.y() * g.y();
  }
  if (std::hypot(sin_sum, cos_sum) < 1e-12) {
    throw std::invalid_argument("alignPositionYaw: no horizontal motion; yaw is not observable");
  }
  Alignment a;
  a.R = Eigen::AngleAxisd(std::atan2(sin_sum, cos_sum), Eigen::Vector3d::UnitZ()).matrix();
  a.t = mu_g - a.R * mu_e;
  return a;
}

Alignment computeAlignment(const std::vector<Eigen::Vector3d>& est,
                           const std::vector<Eigen::Vector3d>& gt, AlignmentMode mode) {
  switch (mode) {
    case AlignmentMode::kNone:
      return Alignment{};
    case AlignmentMode::kSe3:
      return alignUmeyama(est, gt, false);
    case AlignmentMode::kSim3:
      return alignUmeyama(est, gt, true);
    case AlignmentMode::kPosYaw:
      return alignPositionYaw(est, gt);
  }
  return Alignment{};
}

std::vector<StampedPose> applyAlignment(const Alignment& a, const std::vector<StampedPose>& est) {
  std::vector<StampedPose> out = est;
  const Eigen::Quaterniond qR(a.R);
  for (auto& sp : out) {
    sp.p = a.apply(sp.p);
    sp.q = (qR * sp.q).normalized();
  }
  return out;
}

ErrorStats computeErrorStats(const std::vector<double>& errors) {
  ErrorStats s;
  s.count = errors.size();
  if (errors.empty()) return s;
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  const double n = static_cast<double>(sorted.size());
  double sum = 0.0, sum_sq = 0.0;
  for (double e : sorted) {
    sum += e;
    sum_sq += e * e;
  }
  s.mean = sum / n;
  s.rmse = std::sqrt(sum_sq / n);
  double var = 0.0;
  for (double e : sorted) var += (e - s.mean) * (e - s.mean);
  s.std = std::sqrt(var / n);
  s.min = sorted.front();
  s.max = sorted.back();
  const size_t mid = sorted.size() / 2;
  s.median = sorted.size() % 2 == 1 ? sorted[mid] : 0.5 * (sorted[mid - 1] + sorted[mid]);
  return s;
}

AteResult computeAte(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt) {
  checkSameSize("computeAte", est.size(), gt.size());
  if (est.empty()) throw std::invalid_argument("computeAte: no associated poses");
  AteResult r;
  r.translation_errors.reserve(est.size());
  r.rotation_errors_deg.reserve(est.size());
  for (size_t i = 0; i < est.size(); ++i) {
    r.translation_errors.push_back((gt[i].p - est[i].p).norm());
    r.rotation_errors_deg.push_back(rotationAngleDeg(gt[i].q.conjugate() * est[i].q));
  }
  r.translation = computeErrorStats(r.translation_errors);
  r.rotation_deg = computeErrorStats(r.rotation_errors_deg);
  return r;
}

RpeResult computeRpe(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt,
                     double delta, RpeUnit unit) {
  checkSameSize("computeRpe", est.size(), gt.size());
  if (!(delta > 0.0)) throw std::invalid_argument("computeRpe: delta must be > 0");
  RpeResult r;
  const size_t n = est.size();
  if (unit == RpeUnit::kFrames) {
    if (delta != std::floor(delta)) {
      throw std::invalid_argument("computeRpe: delta in frames must be a whole number");
    }
    const auto step = static_cast<size_t>(delta);
    for (size_t i = 0; i + step < n; i += step) r.pairs.emplace_back(i, i + step);
  } else {
    size_t i = 0;
    double path = 0.0;
    for (size_t j = 1; j < n; ++j) {
      path += (gt[j].p - gt[j - 1].p).norm();
      if (path >= delta) {
        r.pairs.emplace_back(i, j);
        i = j;
        path = 0.0;
      }
    }
  }
  for (const auto& [i, j] : r.pairs) {
    // Relative motions in the frame of pose i; E = dQ^-1 dP.
    const Eigen::Quaterniond dq_gt = gt[i].q.conjugate() * gt[j].q;
    const Eigen::Vector3d dp_gt = gt[i].q.conjugate() * (gt[j].p - gt[i].p);
    const Eigen::Quaterniond dq_est = est[i].q.conjugate() * est[j].q;
    const Eigen::Vector3d dp_est = est[i].q.conjugate() * (est[j].p - est[i].p);
    const Eigen::Vector3d e_t = dq_gt.conjugate() * (dp_est - dp_gt);
    r.translation_errors.push_back(e_t.norm());
    r.rotation_errors_deg.push_back(rotationAngleDeg(dq_gt.conjugate() * dq_est));
  }
  r.translation = computeErrorStats(r.translation_errors);
  r.rotation_deg = computeErrorStats(r.rotation_errors_deg);
  return r;
}

double pathLength(const std::vector<StampedPose>& poses) {
  double len = 0.0;
  for (size_t k = 1; k < poses.size(); ++k) len += (poses[k].p - poses[k - 1].p).norm();
  return len;
}

}  // namespace superodom
