// Degeneracy: a synthetic corridor (two parallel walls, floor and ceiling, no end walls) is
// flagged degenerate along its axis, with a large covariance along the axis and a small one
// across; a closed room is not degenerate. Also checks the eigenbasis inflation itself.
#include "cloud_registration.h"
#include "degeneracy.h"

#include <gtest/gtest.h>

#include <iostream>
#include <random>

namespace superodom {
namespace lidar {
namespace {

// Points sampled uniformly on the corridor surfaces (axis x, width 3 m, height 2.5 m), plus
// end walls at x = +-half_length when closed.
std::vector<Vec3> corridor(std::mt19937& rng, double half_length, bool closed, size_t n) {
  std::uniform_real_distribution<double> ux(-half_length, half_length), uy(-1.5, 1.5),
      uz(-1.2, 1.3);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_int_distribution<int> face(0, closed ? 5 : 3);
  std::vector<Vec3> pts;
  for (size_t i = 0; i < n; ++i) {
    switch (face(rng)) {
      case 0:
        pts.emplace_back(ux(rng), -1.5 + noise(rng), uz(rng));
        break;
      case 1:
        pts.emplace_back(ux(rng), 1.5 + noise(rng), uz(rng));
        break;
      case 2:
        pts.emplace_back(ux(rng), uy(rng), -1.2 + noise(rng));
        break;
      case 3:
        pts.emplace_back(ux(rng), uy(rng), 1.3 + noise(rng));
        break;
      case 4:
        pts.emplace_back(-half_length + noise(rng), uy(rng), uz(rng));
        break;
      default:
        pts.emplace_back(half_length + noise(rng), uy(rng), uz(rng));
        break;
    }
  }
  return pts;
}

RegistrationResult registerCorridor(bool closed) {
  std::mt19937 rng(2024);
  const auto target = corridor(rng, 12.0, closed, 60000);
  auto source = corridor(rng, 12.0, closed, 30000);
  // The source is seen from a pose 0.3 m further along and 0.05 m to the side.
  const Pose T_target_source = Pose::fromXyzRpy(0.3, 0.05, 0.0, 0.0, 0.0, 0.02);
  for (auto& p : source) p = T_target_source.inverse() * p;
  // The IMU-like prior knows the motion to 0.1 m / 0.02 rad: it carries the degenerate axis.
  PosePrior prior;
  prior.T = T_target_source;
  prior.T.t.y() += 0.03;
  prior.covariance.setZero();
  prior.covariance.diagonal() << 0.01, 0.01, 0.01, 4e-4, 4e-4, 4e-4;
  RegistrationParams params;
  return registerClouds(source, target, prior.T, &prior, params);
}

TEST(Degeneracy, CorridorIsDegenerateAlongItsAxis) {
  const RegistrationResult r = registerCorridor(false);
  ASSERT_TRUE(r.icp.valid);
  std::cout << "corridor: eigenvalues/m " << r.degeneracy.eigenvalues.transpose()
            << "; degenerate: " << r.degeneracy.summary() << "; var x " << r.covariance(0, 0)
            << " m^2, var y " << r.covariance(1, 1) << " m^2, var z " << r.covariance(2, 2)
            << " m^2\n";
  ASSERT_EQ(r.degeneracy.degenerate.size(), 1u) << r.degeneracy.summary();
  EXPECT_EQ(r.degeneracy.directions[0], "translation along x");
  const Vec6 v = r.degeneracy.eigenvectors.col(r.degeneracy.degenerate[0]);
  EXPECT_GT(std::abs(v(0)), 0.99);
  EXPECT_GT(r.covariance(0, 0), 0.5 * DegeneracyParams{}.degenerate_variance);
  // Across: centimetre-level (sigma < 3 cm, < 2 deg), six orders of magnitude below the axis.
  EXPECT_LT(r.covariance(1, 1), 1e-3);
  EXPECT_LT(r.covariance(2, 2), 1e-3);
  for (int i = 3; i < 6; ++i) EXPECT_LT(r.covariance(i, i), 1e-3);
  // Across the corridor the scan still pins the pose: y is corrected away from the prior.
  EXPECT_NEAR(r.icp.T.t.y(), 0.05, 0.01);
  EXPECT_EQ(Eigen::LLT<Mat6>(r.covariance).info(), Eigen::Success);
}

TEST(Degeneracy, ClosedRoomIsNotDegenerate) {
  const RegistrationResult r = registerCorridor(true);
  ASSERT_TRUE(r.icp.valid);
  EXPECT_FALSE(r.degeneracy.isDegenerate())
      << r.degeneracy.summary() << " corr " << r.icp.num_correspondences[0] << "/"
      << r.icp.num_correspondences[1] << "/" << r.icp.num_correspondences[2] << " ev "
      << r.degeneracy.eigenvalues.transpose();
  EXPECT_LT(r.covariance(0, 0), 1e-3);
  EXPECT_NEAR(r.icp.T.t.x(), 0.3, 0.01);
}

TEST(Degeneracy, InflatesOnlyInTheEigenbasis) {
  // N = diag(100, 100, 0, 400, 400, 400) over 100 rows: translation along z is unobserved.
  Mat6 N = Mat6::Zero();
  N.diagonal() << 100, 100, 1e-9, 400, 400, 400;
  DegeneracyParams p;
  const DegeneracyResult d = analyzeDegeneracy(N, 100, 0.01, p);
  ASSERT_EQ(d.degenerate.size(), 1u);
  EXPECT_EQ(d.directions[0], "translation along z");
  EXPECT_NEAR(d.covariance(2, 2), p.degenerate_variance, 1e-9);
  EXPECT_NEAR(d.covariance(0, 0), 0.01 / 100, 1e-12);
  EXPECT_NEAR(d.covariance(3, 3), 0.01 / 400, 1e-12);
  EXPECT_EQ(describeDirection((Vec6() << 0, 0, 0.1, 0, -0.9, 0).finished()), "rotation about y");
  EXPECT_THROW(analyzeDegeneracy(N, 0, 0.01, p), std::invalid_argument);
}

TEST(Degeneracy, NoiseTiltedTranslationIsSnappedAndMarginalised) {
  // A corridor's normal matrix over 1000 rows, x unobserved, but noise in the normals couples x
  // with pitch (N_x,pitch): the weakest eigenvector is x tilted by ~2e-4 towards pitch.
  Mat6 N = Mat6::Zero();
  N.diagonal() << 2.0, 400, 120, 20000, 30000, 50000;
  N(0, 4) = N(4, 0) = 6.0;
  const double s2 = 4e-4;
  DegeneracyParams p;
  const DegeneracyResult d = analyzeDegeneracy(N, 1000, s2, p);
  ASSERT_EQ(d.degenerate.size(), 1u);
  EXPECT_EQ(d.directions[0], "translation along x");
  const Vec6 v = d.eigenvectors.col(d.degenerate[0]);
  ASSERT_GT(std::abs(v(4)), 1e-4);  // the eigenvector really is tilted
  // No correlation is left between the unobserved axis and anything else.
  EXPECT_NEAR(d.covariance(0, 0), p.degenerate_variance, 1e-9);
  for (int i = 1; i < 6; ++i) EXPECT_NEAR(d.covariance(0, i), 0.0, 1e-12) << i;
  // The rest is the marginal covariance with x unknown: the inverse of the Schur complement.
  const Eigen::Matrix<double, 5, 5> Noo = N.bottomRightCorner<5, 5>();
  const Eigen::Matrix<double, 5, 1> Nox = N.col(0).tail<5>();
  const Eigen::Matrix<double, 5, 5> expected = s2 * (Noo - Nox * Nox.transpose() / N(0, 0)).inverse();
  EXPECT_LT((d.covariance.bottomRightCorner<5, 5>() - expected).norm(), 1e-9 * expected.norm());
  // Inflating along the tilted eigenvector instead would have put 100 * v_pitch^2 on pitch.
  EXPECT_LT(d.covariance(4, 4), 1e-2 * p.degenerate_variance * v(4) * v(4));
  EXPECT_EQ(Eigen::LLT<Mat6>(d.covariance).info(), Eigen::Success);
}

TEST(Degeneracy, ScrewDirectionIsKeptAsTheEigenvector) {
  // A genuinely mixed weak direction (translation and rotation alike, the stairwell's screw):
  // no snapping, the inflation stays in the eigenbasis.
  Vec6 w;
  w << 0.2, 0.0, -0.9, 0.2, -0.3, 0.05;
  w.normalize();
  Mat6 N = 500.0 * Mat6::Identity() - (500.0 - 5.0) * w * w.transpose();
  DegeneracyParams p;
  const DegeneracyResult d = analyzeDegeneracy(N, 1000, 1e-4, p);
  ASSERT_EQ(d.degenerate.size(), 1u);
  const Mat6 expected = p.degenerate_variance * w * w.transpose() +
                        1e-4 / 500.0 * (Mat6::Identity() - w * w.transpose());
  EXPECT_LT((d.covariance - expected).norm(), 1e-9 * expected.norm());
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
