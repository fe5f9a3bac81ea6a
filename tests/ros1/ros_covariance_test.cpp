// The 15x15 IMU-state covariance mapped into nav_msgs/Odometry's pose and twist layouts,
// checked against a Monte-Carlo propagation through the exact (nonlinear) maps: rotation
// errors about the fixed world axes for the pose, v_B = R^T v_W and omega_B = gyro - b_g for
// the twist.
#include "core/ros1/ros_covariance.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>

using superodom::ros1::poseCovarianceToRos;
using superodom::ros1::twistCovarianceToRos;

namespace {

using Mat15 = Eigen::Matrix<double, 15, 15, Eigen::RowMajor>;
using Mat6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;

Eigen::Matrix3d expSO3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}
Eigen::Vector3d logSO3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

struct Case {
  Mat15 P;
  Eigen::Quaterniond q;
  Eigen::Vector3d v_W;
};

Case makeCase() {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Matrix<double, 15, 15> A;
  for (int i = 0; i < 15; ++i)
    for (int j = 0; j < 15; ++j) A(i, j) = n(rng);
  // Small, correlated errors (first-order regime): sigmas of a few mm / mrad.
  Eigen::Matrix<double, 15, 15> P = 1e-5 * (A * A.transpose());
  Case c;
  c.P = P;
  c.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  c.v_W = Eigen::Vector3d(1.5, -0.4, 0.2);
  return c;
}

}  // namespace

TEST(RosCovariance, PoseRotationBlockIsAboutTheWorldAxes) {
  const Case c = makeCase();
  const double q[4] = {c.q.x(), c.q.y(), c.q.z(), c.q.w()};
  Mat6 ros;
  poseCovarianceToRos(c.P.data(), q, ros.data());
  // Monte Carlo: sample the error state, apply R = R_hat Exp(dtheta_B), read the rotation
  // error back about the fixed axes, Log(R R_hat^T).
  Eigen::LLT<Eigen::Matrix<double, 15, 15>> llt(c.P);
  const Eigen::Matrix<double, 15, 15> L = llt.matrixL();
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 1.0);
  Mat6 mc = Mat6::Zero();
  const int N = 40000;
  const Eigen::Matrix3d R = c.q.toRotationMatrix();
  for (int k = 0; k < N; ++k) {
    Eigen::Matrix<double, 15, 1> z;
    for (int i = 0; i < 15; ++i) z[i] = n(rng);
    const Eigen::Matrix<double, 15, 1> e = L * z;
    Eigen::Matrix<double, 6, 1> y;
    y.head<3>() = e.head<3>();
    y.tail<3>() = logSO3(R * expSO3(e.segment<3>(3)) * R.transpose());
    mc += y * y.transpose() / N;
  }
  EXPECT_LT((ros - mc).cwiseAbs().maxCoeff(), 0.03 * mc.diagonal().maxCoeff());
  EXPECT_TRUE(ros.isApprox(ros.transpose(), 0.0));
  // Translation block passes through unchanged.
  EXPECT_TRUE((ros.topLeftCorner<3, 3>().isApprox(c.P.topLeftCorner<3, 3>(), 1e-12)));
}

TEST(RosCovariance, TwistIsTheBodyVelocityAndTheBiasCorrectedRate) {
  const Case c = makeCase();
  const double q[4] = {c.q.x(), c.q.y(), c.q.z(), c.q.w()};
  const double v[3] = {c.v_W.x(), c.v_W.y(), c.v_W.z()};
  const double white = 4e-6;  // gyro white-noise variance of one sample [rad^2/s^2]
  Mat6 ros;
  twistCovarianceToRos(c.P.data(), q, v, white, ros.data());
  Eigen::LLT<Eigen::Matrix<double, 15, 15>> llt(c.P);
  const Eigen::Matrix<double, 15, 15> L = llt.matrixL();
  std::mt19937 rng(13);
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Matrix3d R = c.q.toRotationMatrix();
  const Eigen::Vector3d vB = R.transpose() * c.v_W;
  Mat6 mc = Mat6::Zero();
  const int N = 40000;
  for (int k = 0; k < N; ++k) {
    Eigen::Matrix<double, 15, 1> z;
    for (int i = 0; i < 15; ++i) z[i] = n(rng);
    const Eigen::Matrix<double, 15, 1> e = L * z;
    const Eigen::Matrix3d Rk = R * expSO3(e.segment<3>(3));
    Eigen::Matrix<double, 6, 1> y;
    y.head<3>() = Rk.transpose() * (c.v_W + e.segment<3>(6)) - vB;
    y.tail<3>() = -e.segment<3>(12) + std::sqrt(white) * Eigen::Vector3d(n(rng), n(rng), n(rng));
    mc += y * y.transpose() / N;
  }
  EXPECT_LT((ros - mc).cwiseAbs().maxCoeff(), 0.03 * mc.diagonal().maxCoeff());
  EXPECT_TRUE(ros.isApprox(ros.transpose(), 0.0));
}
