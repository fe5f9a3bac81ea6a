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

std::vector<PoseMatrix> toPoseMatrices(const std::vector<StampedPose>& poses) {
  std::vector<PoseMatrix> out(poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    out[i].R = poses[i].q.normalized().toRotationMatrix();
    out[i].p = poses[i].p;
  }
  return out;
}

std::vector<PoseMatrix> applyAlignment(const Alignment& a, const std::vector<PoseMatrix>& poses) {
  std::vector<PoseMatrix> out(poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    out[i].R = a.R * poses[i].R;
    out[i].p = a.apply(poses[i].p);
  }
  return out;
}

std::vector<IndexPair> rpePairsByFrames(size_t n, size_t delta, bool all_pairs) {
  std::vector<IndexPair> pairs;
  if (delta == 0) return pairs;
  if (all_pairs) {
    for (size_t i = 0; i + delta < n; ++i) pairs.emplace_back(i, i + delta);
  } else {
    for (size_t i = 0; i + delta < n; i += delta) pairs.emplace_back(i, i + delta);
  }
  return pairs;
}

namespace {

// |a - b| with the squares summed in x, y, z order (as numpy's row-wise norm does), so that the
// path lengths and hence the pair choice at an exact threshold are evo's.
double stepLength(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double dx = a.x() - b.x(), dy = a.y() - b.y(), dz = a.z() - b.z();
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace

std::vector<IndexPair> rpePairsByPath(const std::vector<Eigen::Vector3d>& positions, double delta,
                                      double tol_m, bool all_pairs) {
  std::vector<IndexPair> pairs;
  const size_t n = positions.size();
  if (n < 2) return pairs;
  if (!all_pairs) {
    std::vector<size_t> kept;
    double path = 0.0;
    for (size_t k = 1; k < n; ++k) {
      path += stepLength(positions[k], positions[k - 1]);
      if (path >= delta) {
        kept.push_back(k);
        path = 0.0;
      }
    }
    for (size_t m = 1; m < kept.size(); ++m) pairs.emplace_back(kept[m - 1], kept[m]);
    return pairs;
  }
  // D_k: accumulated path length from index 0 (a running sum, like numpy's cumsum).
  std::vector<double> D(n, 0.0);
  for (size_t k = 1; k < n; ++k) D[k] = D[k - 1] + stepLength(positions[k - 1], positions[k]);
  for (size_t i = 0; i + 1 < n; ++i) {
    // d_j = D_j - D_i is non-decreasing in j, so |d_j - delta| is smallest either at the first
    // j with d_j >= delta or at the first j of the run of equal d just below it; on a tie the
    // earlier index wins (the first minimum, as numpy's argmin).
    auto ahead = [&](size_t j) { return D[j] - D[i]; };
    size_t lo = i + 1, hi = n;  // first j in [i+1, n) with ahead(j) >= delta, n if none
    while (lo < hi) {
      const size_t mid = lo + (hi - lo) / 2;
      if (ahead(mid) >= delta)
        hi = mid;
      else
        lo = mid + 1;
    }
    size_t best = n;
    double best_err = 0.0;
    if (lo > i + 1) {
      size_t below = lo - 1;
      const double v = ahead(below);
      while (below > i + 1 && ahead(below - 1) == v) --below;
      best = below;
      best_err = std::abs(v - delta);
    }
    if (lo < n) {
      const double err = std::abs(ahead(lo) - delta);
      if (best == n || err < best_err) {
        best = lo;
        best_err = err;
      }
    }
    if (best != n && best_err <= tol_m) pairs.emplace_back(i, best);
  }
  return pairs;
}

namespace {

// [R^T, -R^T p]: the inverse of a rigid motion, used as evo uses it even when R is not exactly
// orthonormal.
PoseMatrix inverse(const PoseMatrix& T) {
  PoseMatrix inv;
  inv.R = T.R.transpose();
  inv.p = -(inv.R * T.p);
  return inv;
}

PoseMatrix compose(const PoseMatrix& A, const PoseMatrix& B) {
  PoseMatrix c;
  c.R = A.R * B.R;
  c.p = A.R * B.p + A.p;
  return c;
}

// Rotation angle of a (nearly) orthonormal matrix through its quaternion, built from the largest
// of the diagonal and the trace and then normalised (the construction of scipy's
// Rotation.from_matrix, which evo's so3_log_angle uses); the angle is 2 atan2(|v|, |w|) [deg].
double matrixAngleDeg(const Eigen::Matrix3d& m) {
  const double tr = m.trace();
  double q[4];  // x, y, z, w
  int choice = 3;
  double best = tr;
  for (int d = 0; d < 3; ++d) {
    if (m(d, d) > best) {
      best = m(d, d);
      choice = d;
    }
  }
  if (choice == 3) {
    q[0] = m(2, 1) - m(1, 2);
    q[1] = m(0, 2) - m(2, 0);
    q[2] = m(1, 0) - m(0, 1);
    q[3] = 1.0 + tr;
  } else {
    const int i = choice, j = (i + 1) % 3, k = (j + 1) % 3;
    q[i] = 1.0 - tr + 2.0 * m(i, i);
    q[j] = m(j, i) + m(i, j);
    q[k] = m(k, i) + m(i, k);
    q[3] = m(k, j) - m(j, k);
  }
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  const double v = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]) / norm;
  return 2.0 * std::atan2(v, std::abs(q[3]) / norm) * kRadToDeg;
}

}  // namespace

RpeResult computeRpe(const std::vector<PoseMatrix>& est, const std::vector<PoseMatrix>& gt,
                     const RpeOptions& o) {
  checkSameSize("computeRpe", est.size(), gt.size());
  if (!(o.delta > 0.0)) throw std::invalid_argument("computeRpe: delta must be > 0");
  if (!(o.delta_tol >= 0.0)) throw std::invalid_argument("computeRpe: delta_tol must be >= 0");
  RpeResult r;
  const auto& base = o.pairs_from_reference ? gt : est;
  if (o.unit == RpeUnit::kFrames) {
    if (o.delta != std::floor(o.delta)) {
      throw std::invalid_argument("computeRpe: delta in frames must be a whole number");
    }
    r.pairs = rpePairsByFrames(base.size(), static_cast<size_t>(o.delta), o.all_pairs);
  } else {
    std::vector<Eigen::Vector3d> p(base.size());
    for (size_t k = 0; k < base.size(); ++k) p[k] = base[k].p;
    r.pairs = rpePairsByPath(p, o.delta, o.delta * o.delta_tol, o.all_pairs);
  }
  r.translation_errors.reserve(r.pairs.size());
  r.rotation_errors_deg.reserve(r.pairs.size());
  for (const auto& [i, j] : r.pairs) {
    const PoseMatrix q_rel = compose(inverse(gt[i]), gt[j]);
    const PoseMatrix p_rel = compose(inverse(est[i]), est[j]);
    const PoseMatrix e = compose(inverse(q_rel), p_rel);
    r.translation_errors.push_back(e.p.norm());
    r.rotation_errors_deg.push_back(matrixAngleDeg(e.R));
  }
  r.translation = computeErrorStats(r.translation_errors);
  r.rotation_deg = computeErrorStats(r.rotation_errors_deg);
  return r;
}

RpeResult computeRpe(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt,
                     const RpeOptions& o) {
  return computeRpe(toPoseMatrices(est), toPoseMatrices(gt), o);
}

double pathLength(const std::vector<StampedPose>& poses) {
  double len = 0.0;
  for (size_t k = 1; k < poses.size(); ++k) len += (poses[k].p - poses[k - 1].p).norm();
  return len;
}

}  // namespace superodom
