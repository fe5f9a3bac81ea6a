// PCA features: synthetic line, plane and blob neighbourhoods are classified as line, plane and
// point features with the right direction, and the sigma_1D/2D/3D equations hold.
#include "pca_features.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <random>

namespace superodom {
namespace lidar {
namespace {

TEST(PcaFeatures, SigmaEquationsOnKnownEigenvalues) {
  // Points at +-a, +-b, +-c along the axes: covariance diag(2a^2, 2b^2, 2c^2)/6.
  const double a = 3.0, b = 2.0, c = 0.5;
  std::vector<Eigen::Vector3d> pts = {{a, 0, 0},  {-a, 0, 0}, {0, b, 0},
                                      {0, -b, 0}, {0, 0, c},  {0, 0, -c}};
  const PcaResult r = computePca(pts);
  ASSERT_TRUE(r.valid);
  const double s1 = std::sqrt(2 * a * a / 6), s2 = std::sqrt(2 * b * b / 6),
               s3 = std::sqrt(2 * c * c / 6);
  EXPECT_NEAR(r.sigma_1d, (s1 - s2) / s1, 1e-12);
  EXPECT_NEAR(r.sigma_2d, (s2 - s3) / s1, 1e-12);
  EXPECT_NEAR(r.sigma_3d, s3 / s1, 1e-12);
  EXPECT_NEAR(std::abs(r.principal.x()), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(r.normal.z()), 1.0, 1e-12);
  EXPECT_FALSE(computePca({{1, 1, 1}, {1, 1, 1}, {1, 1, 1}}).valid);
  EXPECT_FALSE(computePca({{1, 1, 1}}).valid);
}

TEST(PcaFeatures, ClassifiesLinePlaneAndBlob) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.005);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> scan;
  // A line (a pole) along (1,1,0)/sqrt2 around (10, 0, 0).
  const Eigen::Vector3d dir = Eigen::Vector3d(1, 1, 0).normalized();
  for (int i = 0; i < 200; ++i)
    scan.push_back(Eigen::Vector3d(10, 0, 0) + u(rng) * 1.5 * dir +
                   Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  const size_t line_end = scan.size();
  // A plane (a wall) with normal (0, 0.6, 0.8) around (0, 10, 0).
  const Eigen::Vector3d n(0, 0.6, 0.8), e1(1, 0, 0), e2 = n.cross(e1);
  for (int i = 0; i < 600; ++i)
    scan.push_back(Eigen::Vector3d(0, 10, 0) + 1.5 * u(rng) * e1 + 1.5 * u(rng) * e2 +
                   noise(rng) * n);
  const size_t plane_end = scan.size();
  // A blob (a bush): isotropic scatter around (-10, 0, 0).
  std::normal_distribution<double> blob(0.0, 0.3);
  for (int i = 0; i < 400; ++i)
    scan.push_back(Eigen::Vector3d(-10 + blob(rng), blob(rng), blob(rng)));

  PcaFeatureParams params;
  params.k = 20;
  params.radius = 1.0;
  const auto features = extractPcaFeatures(scan, params);
  ASSERT_EQ(features.size(), scan.size());
  int line_ok = 0, plane_ok = 0, point_ok = 0, dir_ok = 0, normal_ok = 0;
  for (size_t i = 0; i < features.size(); ++i) {
    const auto& f = features[i];
    if (i < line_end) {
      line_ok += f.type == FeatureType::kLine;
      dir_ok += f.type == FeatureType::kLine && std::abs(f.direction.dot(dir)) > 0.99;
    } else if (i < plane_end) {
      plane_ok += f.type == FeatureType::kPlane;
      normal_ok += f.type == FeatureType::kPlane && std::abs(f.direction.dot(n)) > 0.99;
    } else {
      point_ok += f.type == FeatureType::kPoint;
    }
  }
  EXPECT_GT(line_ok, 0.95 * line_end);
  EXPECT_GT(dir_ok, 0.95 * line_end);
  EXPECT_GT(plane_ok, 0.9 * (plane_end - line_end));
  EXPECT_GT(normal_ok, 0.9 * (plane_end - line_end));
  EXPECT_GT(point_ok, 0.80 * (scan.size() - plane_end));
}

// The neighbour-list overload (used on k-NN and radius results without copying them) gives
// bit-identical results to the point-list one.
TEST(PcaFeatures, NeighborListPcaIsBitIdenticalToPointListPca) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Eigen::Vector3d> pts;
    std::vector<Neighbor> nb;
    for (int i = 0; i < 3 + 7 * trial; ++i) {
      const Eigen::Vector3d p(100.0 + n(rng), -50.0 + 0.3 * n(rng), 0.01 * trial * n(rng));
      pts.push_back(p);
      nb.push_back(Neighbor{p, 0.0});
    }
    const PcaResult a = computePca(pts), b = computePca(nb);
    EXPECT_EQ(a.valid, b.valid);
    EXPECT_EQ(a.mean, b.mean);
    EXPECT_EQ(a.eigenvalues, b.eigenvalues);
    EXPECT_EQ(a.normal, b.normal);
    EXPECT_EQ(a.principal, b.principal);
    EXPECT_EQ(a.sigma_3d, b.sigma_3d);
  }
  EXPECT_FALSE(computePca(std::vector<Neighbor>(2)).valid);
}

// The one-pass PCA from moments about a nearby origin (DynamicOctreeMap::radiusMoments) equals
// the two-pass PCA to rounding, also for thin planes far from the map origin.
TEST(PcaFeatures, MomentPcaMatchesTwoPassPca) {
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d origin(300.0 + trial, -200.0, 15.0);
    std::vector<Eigen::Vector3d> pts;
    PointMoments m;
    m.origin = origin + Eigen::Vector3d(0.2, -0.1, 0.0);  // the query point, not the mean
    for (int i = 0; i < 3 + 17 * trial; ++i) {
      // A plane 1.5 m across with 1 mm to 1 cm thickness: lambda_3 down to ~1e-6 m^2.
      const Eigen::Vector3d p =
          origin + Eigen::Vector3d(0.7 * n(rng), 0.5 * n(rng), (1e-3 + 5e-4 * trial) * n(rng));
      pts.push_back(p);
      const Eigen::Vector3d d = p - m.origin;
      ++m.count;
      m.sum += d;
      m.outer += d * d.transpose();
    }
    const PcaResult a = computePca(pts), b = computePcaFromMoments(m);
    ASSERT_EQ(a.valid, b.valid);
    EXPECT_EQ(a.count, b.count);
    EXPECT_LT((a.mean - b.mean).norm(), 1e-12);
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(a.eigenvalues(i), b.eigenvalues(i), 1e-12 + 1e-9 * a.eigenvalues(i));
    EXPECT_GT(std::abs(a.normal.dot(b.normal)), 1.0 - 1e-9);
    EXPECT_NEAR(a.sigma_3d, b.sigma_3d, 1e-6);
  }
  PointMoments two;
  two.count = 2;
  EXPECT_FALSE(computePcaFromMoments(two).valid);
}

TEST(PcaFeatures, IsolatedPointsAreInvalidAndBadParamsThrow) {
  const std::vector<Eigen::Vector3d> scan = {{0, 0, 0}, {5, 0, 0}, {0, 5, 0}};
  for (const auto& f : extractPcaFeatures(scan, PcaFeatureParams{}))
    EXPECT_EQ(f.type, FeatureType::kInvalid);
  PcaFeatureParams bad;
  bad.k = 2;
  EXPECT_THROW(extractPcaFeatures(scan, bad), std::invalid_argument);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
