// Replays the real Husky drive of robot_localization's test1.bag (CSV exports beside the bag)
// through the wheel plugin. The fake host's prediction is the orientation integrated from the
// bag's own gyro (imu.csv), so the slip gate compares the wheels' yaw with the IMU's; position
// is unknown to it (huge covariance). Checks: the chained factors reproduce the ~359 m path and
// the wheel controller's own dead-reckoned end pose, and the IMU agrees with the wheels except
// on a small fraction of the drive.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "tests/wheel/fake_host.h"

namespace superodom::test {
namespace {

const std::string kData =
    std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data/robot_localization_husky_test1/";

// "1432235498.027976036" -> ns without the rounding of a double.
sod_time_ns parseStamp(const std::string& s) {
  const size_t dot = s.find('.');
  sod_time_ns sec = std::stoll(s.substr(0, dot));
  std::string frac = dot == std::string::npos ? "" : s.substr(dot + 1);
  frac.resize(9, '0');
  return sec * 1000000000LL + std::stoll(frac);
}

// Rows of a CSV export: column 0 as a stamp, the rest as doubles.
struct Row {
  sod_time_ns t;
  std::vector<double> v;  // columns 1.. (index 0 = t_bag)
};
std::vector<Row> readCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::vector<Row> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    std::string cell;
    Row r;
    std::getline(ss, cell, ',');
    r.t = parseStamp(cell);
    while (std::getline(ss, cell, ',')) r.v.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

Eigen::Matrix3d expSO3(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, phi / a).toRotationMatrix();
}

// Orientation of B in an arbitrary W, integrated from the gyro samples (zero-order hold).
class GyroPrediction {
 public:
  explicit GyroPrediction(const std::vector<Row>& imu) {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    for (size_t i = 0; i < imu.size(); ++i) {
      const Eigen::Vector3d w(imu[i].v[5], imu[i].v[6], imu[i].v[7]);
      if (i > 0) R = R * expSO3(w_.back() * ((imu[i].t - t_.back()) * 1e-9));
      t_.push_back(imu[i].t);
      w_.push_back(w);
      R_.push_back(R);
    }
  }
  // Stamp of the newest IMU sample at or before t (what a time-ordered replay has seen).
  sod_time_ns newestSampleAtOrBefore(sod_time_ns t) const {
    const auto it = std::upper_bound(t_.begin(), t_.end(), t);
    return it == t_.begin() ? t_.front() - 1 : *(it - 1);
  }
  bool operator()(sod_time_ns t, sod_imu_state* s) const {
    if (t < t_.front() || t > t_.back()) return false;
    const size_t i = std::upper_bound(t_.begin(), t_.end(), t) - t_.begin() - 1;
    const Eigen::Quaterniond q(R_[i] * expSO3(w_[i] * ((t - t_[i]) * 1e-9)));
    s->t = t;
    s->q_WB[0] = q.x(), s->q_WB[1] = q.y(), s->q_WB[2] = q.z(), s->q_WB[3] = q.w();
    // Position unknown to this prediction; orientation to 2 mrad (gyro noise 0.02 rad/s at
    // 30 Hz over a 0.1 s factor is ~1 mrad, plus an unestimated bias).
    for (int k = 0; k < 15; ++k) s->covariance[k * 15 + k] = k < 3 ? 1e6 : 0.002 * 0.002;
    return true;
  }

 private:
  std::vector<sod_time_ns> t_;
  std::vector<Eigen::Vector3d> w_;
  std::vector<Eigen::Matrix3d> R_;
};

Eigen::Isometry3d huskyT_S_B(bool ros2_swapped) {
  // base_link -> imu_link: x=0, y=-0.3, z=0.52, yaw=-pi/2, pitch=0, roll=+pi/2 (README);
  // the ROS2 script swaps roll and yaw, which the README says is wrong.
  const double yaw = ros2_swapped ? M_PI / 2 : -M_PI / 2;
  const double roll = ros2_swapped ? -M_PI / 2 : M_PI / 2;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.0, -0.3, 0.52);
  return T;
}

struct ReplayResult {
  size_t num_factors = 0, num_rejected = 0, num_degraded = 0;
  double path_length_m = 0;
  Eigen::Isometry3d T_S0_SN = Eigen::Isometry3d::Identity();
  double slip_fraction = 0;  // fraction of factors emitted while degraded
  // RMS over factors of the rotation difference between the wheel factor and the gyro's
  // prediction: full angle, and its component about the base z (yaw) axis [rad].
  double rms_rotation_residual = 0, rms_yaw_residual = 0;
  long num_unchecked = -1;  // factors submitted without an IMU prediction (from stop()'s log)
};

ReplayResult replay(const std::vector<Row>& wheel, const GyroPrediction& gyro, bool ros2_swapped) {
  FakeHost host;
  // As in the core's time-ordered replay, the prediction only reaches the newest IMU sample
  // delivered before the wheel message; factors wait for it (slip/max_delay_s).
  sod_time_ns imu_horizon = 0;
  host.predict = [&gyro, &imu_horizon](sod_time_ns t, sod_imu_state* s) {
    return t <= imu_horizon && gyro(t, s);
  };
  const Eigen::Isometry3d T_S_B = huskyT_S_B(ros2_swapped), T_B_S = T_S_B.inverse();
  host.extrinsics["wheel_odom"] = makePose(T_B_S.translation(), Eigen::Quaterniond(T_B_S.linear()));
  LoadedPlugin plugin(SUPERODOM_WHEEL_PLUGIN_PATH);
  EXPECT_EQ(plugin.create(host, "{}"), SOD_OK) << plugin.error();
  for (const Row& r : wheel) {
    sod_wheel_odometry m;
    std::memset(&m, 0, sizeof(m));
    m.struct_size = sizeof(m);
    m.t = r.t;
    imu_horizon = gyro.newestSampleAtOrBefore(r.t);
    m.kind = SOD_WHEEL_BODY_TWIST;
    for (int i = 0; i < 3; ++i) {
      m.linear[i] = r.v[8 + i];
      m.angular[i] = r.v[11 + i];
    }
    // The bag's twist covariance: diagonal 0.001 (x5) and 0.03 (yaw) (data README).
    for (int i = 0; i < 5; ++i) m.covariance[i * 7] = 0.001;
    m.covariance[35] = 0.03;
    EXPECT_EQ(plugin.send(SOD_MEAS_WHEEL, "wheel_odom", &m), SOD_OK) << plugin.error();
  }
  EXPECT_EQ(plugin.stop(), SOD_OK);

  ReplayResult res;
  for (const LogLine& l : host.logs) {
    const size_t pos = l.message.find(" without an IMU prediction");
    if (pos == std::string::npos) continue;
    const size_t begin = l.message.rfind(", ", pos);
    res.num_unchecked = std::stol(l.message.substr(begin + 2, pos - begin - 2));
  }
  res.num_factors = host.factors.size();
  res.num_rejected = host.rejections.size();
  size_t h = 0, slipping_factors = 0;
  bool degraded = false;
  for (const sod_factor& f : host.factors) {
    while (h < host.health.size() && host.health[h].t <= f.t1)
      degraded = host.health[h++].state != SOD_HEALTH_OK;
    slipping_factors += degraded;
    Eigen::Isometry3d T_B = Eigen::Isometry3d::Identity();
    T_B.linear() = factorRotation(f).toRotationMatrix();
    T_B.translation() = factorTranslation(f);
    const Eigen::Isometry3d T_S = T_S_B * T_B * T_B_S;  // back into base_link
    res.path_length_m += T_S.translation().norm();
    sod_imu_state s0{}, s1{};
    if (gyro(f.t0, &s0) && gyro(f.t1, &s1)) {
      const Eigen::Quaterniond q0(s0.q_WB[3], s0.q_WB[0], s0.q_WB[1], s0.q_WB[2]);
      const Eigen::Quaterniond q1(s1.q_WB[3], s1.q_WB[0], s1.q_WB[1], s1.q_WB[2]);
      const Eigen::AngleAxisd d((q0.inverse() * q1).toRotationMatrix().transpose() * T_B.linear());
      const Eigen::Vector3d phi = d.angle() * d.axis();
      res.rms_rotation_residual += phi.squaredNorm();
      const double yaw = phi.dot(T_B_S.linear() * Eigen::Vector3d::UnitZ());
      res.rms_yaw_residual += yaw * yaw;
    }
    res.T_S0_SN = res.T_S0_SN * T_S;
  }
  for (const HealthReport& r : host.health) res.num_degraded += r.state == SOD_HEALTH_DEGRADED;
  const double n = std::max<size_t>(1, host.factors.size());
  res.slip_fraction = slipping_factors / n;
  res.rms_rotation_residual = std::sqrt(res.rms_rotation_residual / n);
  res.rms_yaw_residual = std::sqrt(res.rms_yaw_residual / n);
  return res;
}

class HuskyReplay : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    wheel_ = new std::vector<Row>(readCsv(kData + "wheel_odom.csv"));
    gyro_ = new GyroPrediction(readCsv(kData + "imu.csv"));
  }
  static void TearDownTestSuite() {
    delete wheel_;
    delete gyro_;
  }
  static std::vector<Row>* wheel_;
  static GyroPrediction* gyro_;
};
std::vector<Row>* HuskyReplay::wheel_ = nullptr;
GyroPrediction* HuskyReplay::gyro_ = nullptr;

TEST_F(HuskyReplay, PathLengthAndEndPoseMatchTheWheelController) {
  ASSERT_EQ(wheel_->size(), 3952u);
  const ReplayResult res = replay(*wheel_, *gyro_, false);
  // One factor per 10 Hz message (two gaps of ~0.2 s are bridged, none restarts).
  EXPECT_EQ(res.num_factors, wheel_->size() - 1);
  EXPECT_EQ(res.num_rejected, 0u);
  // Every factor but the one flushed by stop() waited for and got its IMU slip check.
  EXPECT_EQ(res.num_unchecked, 1);
  // The README's ~359 m, within 2 %.
  EXPECT_NEAR(res.path_length_m, 359.0, 0.02 * 359.0) << res.path_length_m;

  // The controller's own odometry pose (x, y, yaw in its odom frame) of the last message,
  // relative to the first: our chained factors integrate the same twists, so they agree to
  // within the difference of the two integration rules.
  auto pose2d = [](const Row& r) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(r.v[1], r.v[2], 0.0);
    T.linear() = Eigen::Quaterniond(r.v[7], r.v[4], r.v[5], r.v[6]).toRotationMatrix();
    return T;
  };
  const Eigen::Isometry3d rel = pose2d(wheel_->front()).inverse() * pose2d(wheel_->back());
  double controller_path = 0;
  for (size_t i = 1; i < wheel_->size(); ++i)
    controller_path += std::hypot((*wheel_)[i].v[1] - (*wheel_)[i - 1].v[1],
                                  (*wheel_)[i].v[2] - (*wheel_)[i - 1].v[2]);
  EXPECT_NEAR(res.path_length_m, controller_path, 0.005 * controller_path);
  const double end_error = (res.T_S0_SN.translation() - rel.translation()).norm();
  const double yaw_error =
      Eigen::AngleAxisd(res.T_S0_SN.linear().transpose() * rel.linear()).angle();
  EXPECT_LT(end_error, 0.01 * controller_path) << "end-point error " << end_error << " m";
  EXPECT_LT(yaw_error, 0.01) << "yaw error " << yaw_error << " rad";
  std::printf(
      "husky replay: %zu factors, path %.2f m (controller %.2f m), end-point error %.3f m, "
      "yaw error %.4f rad, %zu slip episodes, %.1f %% of factors slip-inflated\n",
      res.num_factors, res.path_length_m, controller_path, end_error, yaw_error, res.num_degraded,
      100 * res.slip_fraction);
}

TEST_F(HuskyReplay, ImuYawAgreesWithWheelsOnlyWithTheCorrectMounting) {
  const ReplayResult right = replay(*wheel_, *gyro_, false);
  const ReplayResult wrong = replay(*wheel_, *gyro_, true);
  std::printf("slip-inflated factors: correct mounting %.1f %%, ROS2-swapped mounting %.1f %%\n",
              100 * right.slip_fraction, 100 * wrong.slip_fraction);
  std::printf(
      "rms rotation residual wheel vs gyro per factor: correct %.4f rad (yaw %.4f), "
      "swapped %.4f rad (yaw %.4f)\n",
      right.rms_rotation_residual, right.rms_yaw_residual, wrong.rms_rotation_residual,
      wrong.rms_yaw_residual);
  // With the README's mounting the wheels' yaw per 0.1 s factor agrees with the gyro to ~5 mrad;
  // the swapped mounting puts the wheel yaw on the wrong IMU axis and triples the residual.
  EXPECT_LT(right.rms_yaw_residual, 0.5 * wrong.rms_yaw_residual);
  // The Husky's reported yaw-rate variance (0.03 rad^2/s^2, i.e. 17 mrad per 0.1 s) is
  // conservative against the gyro, so the slip gate stays quiet on the real drive.
  EXPECT_LT(right.rms_yaw_residual, std::sqrt(0.03) * 0.1);
  EXPECT_LT(right.slip_fraction, 0.05);
}

}  // namespace
}  // namespace superodom::test
