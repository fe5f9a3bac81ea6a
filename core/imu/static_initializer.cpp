#include "core/imu/static_initializer.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace superodom {

StaticInitializer::StaticInitializer(const StaticInitOptions& options) : options_(options) {
  if (!(options.min_duration_s > 0.0) || !(options.max_gyro_std > 0.0) ||
      !(options.max_acc_std > 0.0) || !(options.gravity > 0.0)) {
    throw std::invalid_argument("StaticInitializer: durations, thresholds and gravity must be > 0");
  }
}

Eigen::Quaterniond StaticInitializer::gravityAlignedRotation(const Eigen::Vector3d& acc_B) {
  // R_WB * up_B = e_z, with up_B = acc_B / |acc_B|. FromTwoVectors gives a rotation with some yaw;
  // remove the yaw (ZYX Euler) so that the heading is 0.
  const Eigen::Quaterniond q =
      Eigen::Quaterniond::FromTwoVectors(acc_B.normalized(), Eigen::Vector3d::UnitZ());
  const Eigen::Matrix3d R = q.toRotationMatrix();
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  const Eigen::Quaterniond q_yaw(Eigen::AngleAxisd(-yaw, Eigen::Vector3d::UnitZ()));
  return (q_yaw * q).normalized();
}

std::optional<StaticInitResult> StaticInitializer::tryInitialize(
    const std::vector<ImuSample>& samples, std::string* reason) const {
  auto refuse = [&](const std::string& why) -> std::optional<StaticInitResult> {
    if (reason) *reason = why;
    return std::nullopt;
  };
  if (samples.size() < 2) return refuse("static init: fewer than 2 IMU samples");
  const int64_t t_end = samples.back().t;
  const int64_t window_ns = static_cast<int64_t>(std::llround(options_.min_duration_s * 1e9));
  if (t_end - samples.front().t < window_ns) {
    std::ostringstream s;
    s << "static init: only " << 1e-9 * static_cast<double>(t_end - samples.front().t)
      << " s of IMU data, need " << options_.min_duration_s << " s";
    return refuse(s.str());
  }
  size_t first = samples.size() - 1;
  while (first > 0 && t_end - samples[first - 1].t <= window_ns) --first;
  const double n = static_cast<double>(samples.size() - first);
  Eigen::Vector3d sum_a = Eigen::Vector3d::Zero(), sum_g = Eigen::Vector3d::Zero();
  for (size_t k = first; k < samples.size(); ++k) {
    if (!samples[k].acc.allFinite() || !samples[k].gyro.allFinite()) {
      return refuse("static init: non-finite IMU sample at t=" + std::to_string(samples[k].t));
    }
    sum_a += samples[k].acc;
    sum_g += samples[k].gyro;
  }
  StaticInitResult r;
  r.mean_acc = sum_a / n;
  r.b_g = sum_g / n;
  Eigen::Vector3d var_a = Eigen::Vector3d::Zero(), var_g = Eigen::Vector3d::Zero();
  for (size_t k = first; k < samples.size(); ++k) {
    var_a += (samples[k].acc - r.mean_acc).cwiseAbs2();
    var_g += (samples[k].gyro - r.b_g).cwiseAbs2();
  }
  r.acc_std = (var_a / std::max(1.0, n - 1.0)).cwiseSqrt();
  r.gyro_std = (var_g / std::max(1.0, n - 1.0)).cwiseSqrt();
  // Batch means: the mean of a correlated error (a hand-held start that sways) is worse than
  // sigma / sqrt(n); the spread of the means of B consecutive batches measures it directly
  // (standard error = std of batch means / sqrt(B)).
  r.mean_acc_sigma = r.acc_std / std::sqrt(n);
  constexpr size_t kBatches = 10;
  const size_t count = samples.size() - first;
  if (count >= 2 * kBatches) {
    Eigen::Vector3d var_b = Eigen::Vector3d::Zero();
    for (size_t b = 0; b < kBatches; ++b) {
      const size_t lo = first + b * count / kBatches, hi = first + (b + 1) * count / kBatches;
      Eigen::Vector3d m = Eigen::Vector3d::Zero();
      for (size_t k = lo; k < hi; ++k) m += samples[k].acc;
      m /= static_cast<double>(hi - lo);
      var_b += (m - r.mean_acc).cwiseAbs2();
    }
    const Eigen::Vector3d se =
        (var_b / static_cast<double>(kBatches - 1) / static_cast<double>(kBatches)).cwiseSqrt();
    r.mean_acc_sigma = r.mean_acc_sigma.cwiseMax(se);
  }
  r.t = t_end;
  r.duration_s = 1e-9 * static_cast<double>(t_end - samples[first].t);
  std::ostringstream s;
  if (r.gyro_std.maxCoeff() > options_.max_gyro_std) {
    s << "static init: moving (gyro std " << r.gyro_std.maxCoeff() << " rad/s > "
      << options_.max_gyro_std << ")";
    return refuse(s.str());
  }
  if (r.acc_std.maxCoeff() > options_.max_acc_std) {
    s << "static init: moving (accel std " << r.acc_std.maxCoeff() << " m/s^2 > "
      << options_.max_acc_std << ")";
    return refuse(s.str());
  }
  const double g_err = std::abs(r.mean_acc.norm() - options_.gravity);
  if (g_err > options_.max_gravity_error) {
    s << "static init: mean |acc| " << r.mean_acc.norm() << " m/s^2 differs from gravity "
      << options_.gravity << " by more than " << options_.max_gravity_error;
    return refuse(s.str());
  }
  r.q_WB = gravityAlignedRotation(r.mean_acc);
  if (reason) reason->clear();
  return r;
}

}  // namespace superodom
