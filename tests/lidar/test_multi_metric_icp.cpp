// Multi-metric ICP: analytic Jacobians vs central differences, and registration of the real
// small_gicp scan pair against its reference T_target_source (0.5 deg / 5 cm).
#include "cloud_registration.h"
#include "multi_metric_icp.h"
#include "point_cloud_io.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>
#include <random>

namespace superodom {
namespace lidar {
namespace {

const std::string kData =
    std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data/small_gicp_scan_pair";

// Central-difference Jacobian of a 6-parameter cost function (any number of residuals).
Eigen::MatrixXd numericJacobianX(const ceres::CostFunction& f, const Vec6& x) {
  const int m = f.num_residuals();
  Eigen::MatrixXd J(m, 6);
  const double h = 1e-6;
  for (int j = 0; j < 6; ++j) {
    Vec6 xp = x, xm = x;
    xp(j) += h;
    xm(j) -= h;
    Eigen::VectorXd rp(m), rm(m);
    const double* pp[1] = {xp.data()};
    const double* pm[1] = {xm.data()};
    f.Evaluate(pp, rp.data(), nullptr);
    f.Evaluate(pm, rm.data(), nullptr);
    J.col(j) = (rp - rm) / (2 * h);
  }
  return J;
}

// The same with the residual count fixed at compile time (the single-row factors).
template <int N>
Eigen::Matrix<double, N, 6> numericJacobian(const ceres::CostFunction& f, const Vec6& x) {
  return numericJacobianX(f, x);
}

template <int N>
Eigen::Matrix<double, N, 6> analyticJacobian(const ceres::CostFunction& f, const Vec6& x) {
  Eigen::Matrix<double, N, 6, Eigen::RowMajor> J;
  Eigen::Matrix<double, N, 1> r;
  const double* p[1] = {x.data()};
  double* jac[1] = {J.data()};
  EXPECT_TRUE(f.Evaluate(p, r.data(), jac));
  return J;
}

Pose randomPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Pose T;
  T.R = expSO3(Vec3(n(rng), n(rng), n(rng)) * 0.7);
  T.t = Vec3(n(rng), n(rng), n(rng)) * 3.0;
  return T;
}

TEST(MultiMetricIcp, AnalyticJacobiansMatchNumericalDifferentiation) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Pose T0 = randomPose(rng);
    const Vec3 p(n(rng) * 5, n(rng) * 5, n(rng)), q(n(rng) * 5, n(rng) * 5, n(rng));
    const Vec3 dir = Vec3(n(rng), n(rng), n(rng)).normalized();
    Vec6 x;
    for (int i = 0; i < 6; ++i) x(i) = 0.3 * n(rng);  // away from the linearisation point
    const MultiMetricCost<1> plane(T0, p, q, dir.transpose(), 7.0);
    const MultiMetricCost<3> line(T0, p, q, skew(dir), 3.0);
    const MultiMetricCost<3> point(T0, p, q, Mat3::Identity(), 2.0);
    EXPECT_LT((analyticJacobian<1>(plane, x) - numericJacobian<1>(plane, x)).norm(), 1e-6);
    EXPECT_LT((analyticJacobian<3>(line, x) - numericJacobian<3>(line, x)).norm(), 1e-6);
    EXPECT_LT((analyticJacobian<3>(point, x) - numericJacobian<3>(point, x)).norm(), 1e-6);

    PosePrior prior;
    prior.T = randomPose(rng);
    Eigen::Matrix<double, 6, 6> B = Eigen::Matrix<double, 6, 6>::Random();
    prior.covariance = B * B.transpose() * 0.01 + Mat6::Identity() * 1e-3;
    // Keep the prior rotation within pi of the estimate (Log's branch cut).
    prior.T.R = T0.R * expSO3(Vec3(n(rng), n(rng), n(rng)) * 0.5);
    const PosePriorCost pc(T0, prior);
    const Mat6 Ja = analyticJacobian<6>(pc, x), Jn = numericJacobian<6>(pc, x);
    EXPECT_LT((Ja - Jn).norm(), 1e-5 * std::max(1.0, Jn.norm())) << Ja << "\n\n" << Jn;
  }
}

// The batched cost (all correspondences in one cost function, Cauchy folded into the residual):
// analytic Jacobian vs central differences for residuals far inside, near and far beyond the
// loss scale (both branches of the series/closed form), and its squared norm equals the Cauchy
// objective sum_i c^2 log(1 + |e_i|^2 / c^2) of the per-correspondence residuals e_i, which are
// exactly the MultiMetricCost residuals.
TEST(MultiMetricIcp, BatchCostJacobianAndCauchyObjective) {
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  const double point_sigma = 0.05, c = 2.0;  // c in whitened units (0.1 m / 0.05 m)
  for (int trial = 0; trial < 10; ++trial) {
    const Pose T0 = randomPose(rng);
    std::vector<Correspondence> corr;
    for (int i = 0; i < 30; ++i) {
      Correspondence k;
      k.type = static_cast<FeatureType>(i % 3);
      k.p = Vec3(n(rng) * 5, n(rng) * 5, n(rng));
      // Residual sizes from 1e-4 m (series branch) to 1 m (deep in the Cauchy tail).
      const double size = std::pow(10.0, -4.0 + 4.0 * (i % 10) / 9.0);
      k.q = T0 * k.p + size * Vec3(n(rng), n(rng), n(rng));
      k.direction = Vec3(n(rng), n(rng), n(rng)).normalized();
      k.weight = 0.2 + 0.8 * std::abs(std::sin(i));
      corr.push_back(k);
    }
    const MultiMetricBatchCost cost(T0, corr, point_sigma, c);
    const MultiMetricBatchCost plain(T0, corr, point_sigma, 0.0);
    ASSERT_EQ(cost.num_residuals(), 10 * 1 + 20 * 3);
    for (const double scale : {0.0, 1e-3}) {  // at the linearisation point and away from it
      Vec6 x;
      for (int i = 0; i < 6; ++i) x(i) = scale * n(rng);
      const int m = cost.num_residuals();
      Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> Ja(m, 6);
      Eigen::VectorXd r(m), e(m);
      const double* p[1] = {x.data()};
      double* jac[1] = {Ja.data()};
      ASSERT_TRUE(cost.Evaluate(p, r.data(), jac));
      ASSERT_TRUE(plain.Evaluate(p, e.data(), nullptr));
      const Eigen::MatrixXd Jn = numericJacobianX(cost, x);
      EXPECT_LT((Ja - Jn).norm(), 1e-6 * std::max(1.0, Jn.norm())) << "trial " << trial;
      const Eigen::MatrixXd Jpn = numericJacobianX(plain, x);
      Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> Jp(m, 6);
      double* jacp[1] = {Jp.data()};
      ASSERT_TRUE(plain.Evaluate(p, e.data(), jacp));
      EXPECT_LT((Jp - Jpn).norm(), 1e-6 * std::max(1.0, Jpn.norm()));
      // Objective and rows against the single-correspondence cost functions.
      double cauchy = 0;
      int row = 0;
      for (const auto& k : corr) {
        const int dim = k.type == FeatureType::kPlane ? 1 : 3;
        Eigen::Vector3d ei = Eigen::Vector3d::Zero();
        const double s = k.weight / point_sigma;
        if (k.type == FeatureType::kPlane)
          MultiMetricCost<1>(T0, k.p, k.q, k.direction.transpose(), s)
              .Evaluate(p, ei.data(), nullptr);
        else
          MultiMetricCost<3>(T0, k.p, k.q,
                             k.type == FeatureType::kLine ? skew(k.direction) : Mat3::Identity(), s)
              .Evaluate(p, ei.data(), nullptr);
        EXPECT_LT((ei.head(dim) - e.segment(row, dim)).norm(), 1e-12 * std::max(1.0, ei.norm()));
        cauchy += c * c * std::log1p(ei.squaredNorm() / (c * c));
        row += dim;
      }
      EXPECT_NEAR(r.squaredNorm(), cauchy, 1e-10 * std::max(1.0, cauchy));
    }
  }
  EXPECT_THROW(MultiMetricBatchCost(Pose{}, {}, point_sigma, c), std::invalid_argument);
}

TEST(MultiMetricIcp, PriorRejectsNonPositiveDefiniteCovariance) {
  PosePrior prior;
  prior.covariance = -Mat6::Identity();
  EXPECT_THROW(PosePriorCost(Pose{}, prior), std::invalid_argument);
}

Eigen::Matrix4d readMatrix(const std::string& path) {
  std::ifstream in(path);
  Eigen::Matrix4d M;
  for (int i = 0; i < 16; ++i) in >> M(i / 4, i % 4);
  EXPECT_TRUE(static_cast<bool>(in)) << path;
  return M;
}

TEST(MultiMetricIcp, RealScanPairMatchesReference) {
  const auto source = loadPointCloud(kData + "/source.ply");
  const auto target = loadPointCloud(kData + "/target.ply");
  ASSERT_EQ(source.size(), 69792u);
  ASSERT_EQ(target.size(), 69088u);
  const Pose ref = Pose::fromMatrix(readMatrix(kData + "/T_target_source.txt"));

  RegistrationParams params;
  const RegistrationResult r = registerClouds(source, target, Pose{}, nullptr, params);
  ASSERT_TRUE(r.icp.valid);
  EXPECT_TRUE(r.icp.converged);
  const Pose err = ref.inverse() * r.icp.T;
  const double rot_deg = logSO3(err.R).norm() * 180.0 / M_PI;
  const double trans_m = (r.icp.T.t - ref.t).norm();
  std::cout << "real pair: rotation error " << rot_deg << " deg, translation error "
            << trans_m * 100 << " cm, iterations " << r.icp.iterations << ", correspondences "
            << r.icp.num_correspondences[0] << "/" << r.icp.num_correspondences[1] << "/"
            << r.icp.num_correspondences[2] << " (point/line/plane), rmse " << r.icp.rmse
            << " m, eigenvalues/m " << r.degeneracy.eigenvalues.transpose() << ", sigma_t "
            << std::sqrt(r.covariance.topLeftCorner<3, 3>().trace()) * 100
            << " cm, degenerate: " << r.degeneracy.summary() << "\n";
  RecordProperty("rotation_error_deg", std::to_string(rot_deg));
  RecordProperty("translation_error_m", std::to_string(trans_m));
  EXPECT_LT(rot_deg, 0.5);
  EXPECT_LT(trans_m, 0.05);
  EXPECT_FALSE(r.degeneracy.isDegenerate()) << r.degeneracy.summary();
  // The covariance is SPD.
  EXPECT_EQ(Eigen::LLT<Mat6>(r.covariance).info(), Eigen::Success);
}

TEST(MultiMetricIcp, BadInputThrowsWithContext) {
  EXPECT_THROW(loadPointCloud(kData + "/does_not_exist.ply"), std::runtime_error);
  EXPECT_THROW(registerClouds({}, {Vec3::Zero()}, Pose{}, nullptr, RegistrationParams{}),
               std::invalid_argument);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
