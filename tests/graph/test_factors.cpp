// Every factor's analytic Jacobian against central differences along the manifold tangent,
// and each residual's zero at the true state.
#include <gtest/gtest.h>

#include <random>

#include "core/graph/absolute_pose_factor.h"
#include "core/graph/absolute_position_factor.h"
#include "core/graph/body_velocity_factor.h"
#include "core/graph/gauge_anchor_factor.h"
#include "core/graph/imu_factor.h"
#include "core/graph/marginalization_factor.h"
#include "core/graph/relative_pose_factor.h"
#include "core/imu/so3.h"
#include "tests/graph/jacobian_check.h"
#include "tests/imu/imu_sim.h"

namespace superodom {
namespace {

using test::checkJacobians;

std::mt19937 rng(12345);
double randn() { return std::normal_distribution<double>(0.0, 1.0)(rng); }
Eigen::Vector3d randVec(double s) { return s * Eigen::Vector3d(randn(), randn(), randn()); }

std::vector<double> poseVec(const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  return {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
}
std::vector<double> randomPose() { return poseVec(randVec(2.0), so3::expQuat(randVec(1.0))); }
std::vector<double> vec(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

template <int N>
Eigen::Matrix<double, N, N> randomCovariance(double scale) {
  Eigen::Matrix<double, N, N> A = Eigen::Matrix<double, N, N>::Random();
  return scale * (A * A.transpose() + 0.5 * Eigen::Matrix<double, N, N>::Identity());
}

TEST(ImuFactor, JacobiansMatchNumericalAndZeroAtTruth) {
  test::SimTrajectory traj;
  const Eigen::Vector3d ba(0.05, -0.03, 0.08), bg(0.01, -0.02, 0.005);
  const auto sim = test::simulateImu(traj, 200.0, 1.0, test::eurocNoise(), ba, bg, 3, false);
  const int64_t t0 = 100000000, t1 = 600000000;
  // Linearised at a bias different from the truth, so the first-order correction is exercised.
  const Eigen::Vector3d ba_lin = ba + Eigen::Vector3d(0.01, 0.02, -0.01);
  const Eigen::Vector3d bg_lin = bg + Eigen::Vector3d(-0.002, 0.001, 0.003);
  auto pre = std::make_shared<ImuPreintegration>(
      ImuPreintegration::fromSamples(sim.samples, t0, t1, ba_lin, bg_lin, test::eurocNoise()));
  ImuFactor f(pre, traj.gW());
  const NavState xi = traj.state(t0, ba, bg), xj = traj.state(t1, ba, bg);
  Eigen::Matrix<double, 6, 1> bias;
  bias << ba, bg;
  std::vector<std::vector<double>> x = {poseVec(xi.p_W, xi.q_WB), vec(xi.v_W), vec(bias),
                                        poseVec(xj.p_W, xj.q_WB), vec(xj.v_W), vec(bias)};
  // At the truth the unwhitened residual is the first-order correction error only.
  std::vector<const double*> ps;
  for (auto& b : x) ps.push_back(b.data());
  Eigen::Matrix<double, 15, 1> r;
  ASSERT_TRUE(f.Evaluate(ps.data(), r.data(), nullptr));
  const Eigen::Matrix<double, 15, 1> r_raw = f.sqrtInformation().inverse() * r;
  EXPECT_LT(r_raw.segment<3>(0).norm(), 1e-4);  // [m]
  EXPECT_LT(r_raw.segment<3>(3).norm(), 1e-5);  // [rad]
  EXPECT_LT(r_raw.segment<3>(6).norm(), 3e-4);  // [m/s]
  EXPECT_LT(r_raw.tail<6>().norm(), 1e-15);

  const std::vector<bool> is_pose = {true, false, false, true, false, false};
  checkJacobians(f, x, is_pose, 1e-5, "ImuFactor at truth");
  // Away from the truth (non-zero rotation residual exercises Jr^-1 and the bias coupling).
  for (int trial = 0; trial < 3; ++trial) {
    auto y = x;
    y[0] = poseVec(xi.p_W + randVec(0.1), xi.q_WB * so3::expQuat(randVec(0.1)));
    y[3] = poseVec(xj.p_W + randVec(0.1), xj.q_WB * so3::expQuat(randVec(0.1)));
    for (int k : {1, 4}) {
      for (double& v : y[k]) v += 0.1 * randn();
    }
    for (int k : {2, 5}) {
      for (int i = 0; i < 6; ++i) y[k][i] += (i < 3 ? 0.05 : 0.005) * randn();
    }
    checkJacobians(f, y, is_pose, 1e-5, "ImuFactor perturbed");
  }
}

TEST(RelativePoseFactor, JacobiansAndZeroAtTruth) {
  const auto x0 = randomPose(), x1 = randomPose();
  const Eigen::Vector3d p0(x0.data()), p1(x1.data());
  const Eigen::Quaterniond q0(x0[6], x0[3], x0[4], x0[5]), q1(x1[6], x1[3], x1[4], x1[5]);
  const Eigen::Vector3d t_meas = q0.inverse() * (p1 - p0);
  const Eigen::Quaterniond q_meas = q0.inverse() * q1;
  RelativePoseFactor exact(t_meas, q_meas, randomCovariance<6>(1e-3));
  Eigen::Matrix<double, 6, 1> r;
  const double* ps[] = {x0.data(), x1.data()};
  ASSERT_TRUE(exact.Evaluate(ps, r.data(), nullptr));
  EXPECT_LT(r.norm(), 1e-9);
  RelativePoseFactor f(t_meas + randVec(0.2), q_meas * so3::expQuat(randVec(0.3)),
                       randomCovariance<6>(1e-2));
  checkJacobians(f, {x0, x1}, {true, true}, 1e-6, "RelativePoseFactor");
}

TEST(AbsolutePoseFactor, Jacobians) {
  const auto x = randomPose();
  AbsolutePoseFactor f(randVec(1.0), so3::expQuat(randVec(1.0)), randomCovariance<6>(1e-2));
  checkJacobians(f, {x}, {true}, 1e-6, "AbsolutePoseFactor");
}

TEST(GaugeAnchorFactor, JacobiansAndYawOnly) {
  const auto x = randomPose();
  const Eigen::Quaterniond q_a = so3::expQuat(randVec(1.0));
  GaugeAnchorFactor f(randVec(1.0), q_a, 0.01, 0.002);
  checkJacobians(f, {x}, {true}, 1e-6, "GaugeAnchorFactor");
  // Zero at the anchor; a rotation about z_W moves only the yaw row, one about a horizontal
  // world axis (roll/pitch, observable through gravity) leaves the residual at zero.
  const Eigen::Vector3d p_a(1, 2, 3);
  GaugeAnchorFactor g(p_a, q_a, 0.01, 0.002);
  auto eval = [&](const Eigen::Quaterniond& q) {
    std::vector<double> pose = poseVec(p_a, q);
    const double* params[] = {pose.data()};
    Eigen::Vector4d r;
    g.Evaluate(params, r.data(), nullptr);
    return r;
  };
  EXPECT_LT(eval(q_a).norm(), 1e-12);
  const Eigen::Vector4d yawed = eval(so3::expQuat(Eigen::Vector3d(0, 0, 1e-3)) * q_a);
  EXPECT_NEAR(yawed(3), 1e-3 / 0.002, 1e-6);
  EXPECT_LT(yawed.head<3>().norm(), 1e-12);
  EXPECT_LT(eval(so3::expQuat(Eigen::Vector3d(1e-3, -2e-3, 0)) * q_a).norm(), 1e-6);
  EXPECT_THROW(GaugeAnchorFactor(p_a, q_a, 0.0, 1.0), std::invalid_argument);
}

TEST(AbsolutePositionFactor, JacobiansInWorldAndEnu) {
  const auto x = randomPose();
  const Eigen::Vector3d lever(0.3, -0.1, 0.5);
  AbsolutePositionFactor fw(randVec(1.0), lever, randomCovariance<3>(1e-2));
  checkJacobians(fw, {x}, {true}, 1e-6, "AbsolutePositionFactor");
  AbsolutePositionEnuFactor fe(randVec(1.0), lever, randomCovariance<3>(1e-2));
  checkJacobians(fe, {x, {0.7, 1.0, -2.0, 0.3}}, {true, false}, 1e-6, "AbsolutePositionEnuFactor");
  // Zero at an exact ENU measurement.
  const Eigen::Vector3d p(x.data());
  const Eigen::Quaterniond q(x[6], x[3], x[4], x[5]);
  const double yaw = 0.7;
  const Eigen::Vector3d t_E(1.0, -2.0, 0.3);
  const Eigen::Vector3d meas =
      Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * (p + q * lever) + t_E;
  AbsolutePositionEnuFactor exact(meas, lever, Eigen::Matrix3d::Identity());
  const std::vector<double> enu = {yaw, t_E.x(), t_E.y(), t_E.z()};
  const double* ps[] = {x.data(), enu.data()};
  Eigen::Vector3d r;
  ASSERT_TRUE(exact.Evaluate(ps, r.data(), nullptr));
  EXPECT_LT(r.norm(), 1e-12);
}

TEST(BodyVelocityFactor, Jacobians) {
  const auto x = randomPose();
  BodyVelocityFactor f(randVec(1.0), randomCovariance<3>(1e-2));
  checkJacobians(f, {x, vec(randVec(2.0))}, {true, false}, 1e-6, "BodyVelocityFactor");
}

TEST(Factors, RejectBadCovariances) {
  Eigen::Matrix<double, 6, 6> bad = Eigen::Matrix<double, 6, 6>::Identity();
  bad(2, 2) = -1;
  EXPECT_THROW(RelativePoseFactor(Eigen::Vector3d::Zero(), Eigen::Quaterniond::Identity(), bad),
               std::invalid_argument);
  bad(2, 2) = NAN;
  EXPECT_THROW(AbsolutePoseFactor(Eigen::Vector3d::Zero(), Eigen::Quaterniond::Identity(), bad),
               std::invalid_argument);
  Eigen::Matrix3d asym = Eigen::Matrix3d::Identity();
  asym(0, 1) = 0.5;
  EXPECT_THROW(BodyVelocityFactor(Eigen::Vector3d::Zero(), asym), std::invalid_argument);
  EXPECT_THROW(AbsolutePositionFactor(Eigen::Vector3d(NAN, 0, 0), Eigen::Vector3d::Zero(),
                                      Eigen::Matrix3d::Identity()),
               std::invalid_argument);
}

TEST(MarginalizationFactor, JacobiansAwayFromLinearisationPoint) {
  std::vector<double> pose = randomPose(), vel = vec(randVec(1.0));
  std::vector<BlockInfo> blocks = {poseBlock(pose.data()), euclideanBlock(vel.data(), 3)};
  const Eigen::MatrixXd J = Eigen::MatrixXd::Random(9, 9);
  const Eigen::VectorXd r0 = Eigen::VectorXd::Random(9);
  MarginalizationFactor f(blocks, J, r0);
  // At x0 the residual is r0.
  const double* ps[] = {pose.data(), vel.data()};
  Eigen::VectorXd r(9);
  ASSERT_TRUE(f.Evaluate(ps, r.data(), nullptr));
  EXPECT_LT((r - r0).norm(), 1e-12);
  const Eigen::Vector3d p(pose.data());
  const Eigen::Quaterniond q(pose[6], pose[3], pose[4], pose[5]);
  const auto moved = poseVec(p + randVec(0.3), q * so3::expQuat(randVec(0.4)));
  checkJacobians(f, {moved, vec(Eigen::Vector3d(vel[0] + 0.2, vel[1], vel[2] - 0.1))},
                 {true, false}, 1e-6, "MarginalizationFactor");
}

TEST(Marginalize, SchurComplementEqualsBatchMarginal) {
  // Two poses A, B: an absolute pose on A and a relative pose A->B.
  // Marginalising A must leave on B exactly the information of the batch marginal of B.
  std::vector<double> a = randomPose(), b = randomPose();
  const Eigen::Vector3d pa(a.data()), pb(b.data());
  const Eigen::Quaterniond qa(a[6], a[3], a[4], a[5]), qb(b[6], b[3], b[4], b[5]);
  AbsolutePoseFactor fa(pa + randVec(0.05), qa * so3::expQuat(randVec(0.02)),
                        randomCovariance<6>(1e-3));
  RelativePoseFactor fab(qa.inverse() * (pb - pa) + randVec(0.05),
                         qa.inverse() * qb * so3::expQuat(randVec(0.02)),
                         randomCovariance<6>(1e-3));
  std::vector<MarginalizationTerm> terms = {
      {&fa, nullptr, {poseBlock(a.data())}},
      {&fab, nullptr, {poseBlock(a.data()), poseBlock(b.data())}}};
  auto prior = marginalize(terms, {a.data()});
  ASSERT_TRUE(prior);
  ASSERT_EQ(prior->blocks().size(), 1u);
  // Batch: H over [A, B] from the same two factors, marginal information of B.
  auto jac = [](const ceres::CostFunction& c, std::vector<const double*> ps, int m) {
    std::vector<test::RowMajorMatrix> J;
    std::vector<double*> jp;
    for (size_t k = 0; k < ps.size(); ++k) J.emplace_back(m, 7);
    for (auto& j : J) jp.push_back(j.data());
    Eigen::VectorXd r(m);
    c.Evaluate(ps.data(), r.data(), jp.data());
    Eigen::MatrixXd out(m, 6 * ps.size());
    for (size_t k = 0; k < ps.size(); ++k) out.middleCols(6 * k, 6) = J[k].leftCols(6);
    return std::make_pair(out, r);
  };
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(12, 12);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(12);
  auto [J1, r1] = jac(fa, {a.data()}, 6);
  H.topLeftCorner(6, 6) += J1.transpose() * J1;
  g.head(6) += J1.transpose() * r1;
  auto [J2, r2] = jac(fab, {a.data(), b.data()}, 6);
  H += J2.transpose() * J2;
  g += J2.transpose() * r2;
  const Eigen::MatrixXd cov_B = H.inverse().bottomRightCorner(6, 6);
  const Eigen::MatrixXd H_prior = prior->jacobian().transpose() * prior->jacobian();
  EXPECT_LT((H_prior.inverse() - cov_B).norm(), 1e-9 * cov_B.norm());
  // Gradient: the prior's J^T r0 equals the Schur-complemented gradient.
  const Eigen::MatrixXd Hm = H.topLeftCorner(6, 6);
  const Eigen::VectorXd g_star = g.tail(6) - H.bottomLeftCorner(6, 6) * Hm.inverse() * g.head(6);
  EXPECT_LT((prior->jacobian().transpose() * prior->residualAtLinearization() - g_star).norm(),
            1e-8 * std::max(1.0, g_star.norm()));
}

}  // namespace
}  // namespace superodom
