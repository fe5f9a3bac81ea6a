// VLP-16 model: ranges on a known plane, sweep layout, motion distortion, corridor degeneracy
// and dust returns.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <set>

#include "core/sim/scenario.h"
#include "core/sim/sensors.h"
#include "core/sim/simulator.h"

using namespace superodom::sim;
using V3 = Eigen::Vector3d;

namespace {

World wallWorld(double x_wall) {
  World w;
  Material m;
  m.lidar_reflectivity = 0.5;
  const int id = w.addMaterial(m);
  w.addPlane(0, x_wall, Eigen::Vector2d(-50, -50), Eigen::Vector2d(50, 50), id);
  w.build();
  return w;
}

// Points of a sweep in W, each transformed with the true pose at its own firing time.
std::vector<V3> sweepInWorld(const superodom::Measurement& m, const Trajectory& traj,
                             const LidarParams& p, double t_start) {
  std::vector<V3> out;
  const Eigen::Matrix3d R_B_L = p.T_B_L.rotation.toRotationMatrix();
  for (size_t i = 0; i < m.cloud.size(); ++i) {
    const TrajectoryState s = traj.evaluate(t_start + m.cloud.time_offset[i] * 1e-9);
    const V3 x_L(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]);
    out.push_back(s.p_W + s.R_W_B * (p.T_B_L.translation + R_B_L * x_L));
  }
  return out;
}

// Sum of n n^T over PCA normals of planar neighbourhoods: the geometric information a
// point-to-plane scan matcher gets about translation.
Eigen::Matrix3d normalInformation(const std::vector<V3>& pts) {
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < pts.size(); i += 37) {
    std::vector<std::pair<double, size_t>> d;
    for (size_t j = 0; j < pts.size(); ++j) d.emplace_back((pts[j] - pts[i]).squaredNorm(), j);
    std::partial_sort(d.begin(), d.begin() + 20, d.end());
    if (d[19].first > 0.6 * 0.6) continue;
    V3 mean = V3::Zero();
    for (int k = 0; k < 20; ++k) mean += pts[d[k].second];
    mean /= 20;
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (int k = 0; k < 20; ++k) {
      const V3 e = pts[d[k].second] - mean;
      C += e * e.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    const auto ev = es.eigenvalues();
    if (ev[1] < 0.05 * ev[2] || ev[0] > 0.1 * ev[1]) continue;  // not a clear plane
    const V3 n = es.eigenvectors().col(0);
    info += n * n.transpose();
  }
  return info;
}

}  // namespace

TEST(Lidar, RangesOnAKnownPlane) {
  const World w = wallWorld(10.0);
  LidarParams p;
  p.dropout_probability = 0.0;
  p.range_noise_sigma = 0.0;
  LidarModel lidar(p, 1);
  const Trajectory traj = makeStaticTrajectory(V3(0, 0, 0), 0, 0, 0, 1.0);
  const auto m = lidar.sweep(traj, w, 0.0);
  ASSERT_GT(m.cloud.size(), 4000u);
  ASSERT_EQ(m.cloud.ring.size(), m.cloud.size());
  for (size_t i = 0; i < m.cloud.size(); ++i) {
    const V3 x(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]);
    EXPECT_NEAR(x.x(), 10.0, 1e-4);  // float precision
    // The ring's elevation is the point's elevation.
    EXPECT_NEAR(std::asin(x.z() / x.norm()), lidar.elevationRad(m.cloud.ring[i]), 1e-5);
  }
  // Noise: the range error has the configured sigma.
  LidarParams pn;
  pn.dropout_probability = 0.0;
  LidarModel noisy(pn, 2);
  const auto mn = noisy.sweep(traj, w, 0.0);
  double s2 = 0;
  for (size_t i = 0; i < mn.cloud.size(); ++i) {
    const V3 x(mn.cloud.xyz[3 * i], mn.cloud.xyz[3 * i + 1], mn.cloud.xyz[3 * i + 2]);
    const double r_true = 10.0 / (x.x() / x.norm());
    s2 += std::pow(x.norm() - r_true, 2);
  }
  EXPECT_NEAR(std::sqrt(s2 / mn.cloud.size()), 0.02, 0.002);
}

TEST(Lidar, SweepLayoutTimesAndRings) {
  const Scenario s = makeScenario("courtyard");
  LidarModel lidar(s.rig.lidar, 1);
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 10.0);
  const auto m = lidar.sweep(traj, s.world, 5.0);
  EXPECT_GT(m.cloud.size(), 20000u);  // of 28,800 rays (sky returns nothing)
  EXPECT_LE(m.cloud.size(), 28800u);
  int64_t tmax = 0;
  std::vector<int> per_ring(16, 0);
  for (size_t i = 0; i < m.cloud.size(); ++i) {
    ASSERT_GE(m.cloud.time_offset[i], 0);
    tmax = std::max(tmax, m.cloud.time_offset[i]);
    ASSERT_LT(m.cloud.ring[i], 16);
    ++per_ring[m.cloud.ring[i]];
    if (i > 0) {
      ASSERT_GE(m.cloud.time_offset[i], m.cloud.time_offset[i - 1]);
    }
  }
  EXPECT_GT(tmax, 99'000'000);
  EXPECT_LT(tmax, 100'000'000);
  for (int r = 0; r < 8; ++r) EXPECT_GT(per_ring[r], 1500) << r;  // lower rings hit the ground
}

// Moving sensor: re-projecting each point with the pose at its own time puts it on the wall
// exactly; using one pose for the whole sweep does not (the sweep is motion-distorted).
TEST(Lidar, MotionDistortionFollowsFiringTime) {
  const World w = wallWorld(8.0);
  LidarParams p;
  p.dropout_probability = 0.0;
  p.range_noise_sigma = 0.0;
  LidarModel lidar(p, 1);
  RouteBuilder b(0.5, V3(0, 0, 0), 0.0, 0.0);
  b.turnBy(3.0, 3.0).hold(1.0);  // fast yaw, ~3 rad/s
  const Trajectory traj(UniformCubicBSpline(0.5, b.finish()), {}, 0.0, 1.0);
  const double t0 = 0.6;
  const auto m = lidar.sweep(traj, w, t0);
  const auto pts = sweepInWorld(m, traj, p, t0);
  double worst_exact = 0, worst_single = 0;
  const TrajectoryState s0 = traj.evaluate(t0);
  const Eigen::Matrix3d R_B_L = p.T_B_L.rotation.toRotationMatrix();
  for (size_t i = 0; i < pts.size(); ++i) {
    worst_exact = std::max(worst_exact, std::abs(pts[i].x() - 8.0));
    const V3 x_L(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]);
    const V3 single = s0.p_W + s0.R_W_B * (p.T_B_L.translation + R_B_L * x_L);
    worst_single = std::max(worst_single, std::abs(single.x() - 8.0));
  }
  EXPECT_LT(worst_exact, 1e-4);
  EXPECT_GT(worst_single, 0.5);
}

// The corridor constrains every direction but its axis (x): the normals of its planar patches
// carry no x component.
TEST(Lidar, CorridorIsDegenerateAlongItsAxis) {
  const Scenario s = makeScenario("corridor");
  LidarModel lidar(s.rig.lidar, 1);
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 20.0);
  const auto m = lidar.sweep(traj, s.world, 10.0);
  const auto pts = sweepInWorld(m, traj, s.rig.lidar, 10.0);
  const Eigen::Matrix3d info = normalInformation(pts);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(info);
  EXPECT_GT(std::abs(es.eigenvectors().col(0).x()), 0.99);  // weakest direction = corridor axis
  EXPECT_LT(es.eigenvalues()[0], 0.01 * es.eigenvalues()[2]);
  // Control: the courtyard constrains all three axes.
  const Scenario c = makeScenario("courtyard");
  LidarModel lc(c.rig.lidar, 1);
  const Trajectory tc = makeScenarioTrajectory(c, "walk", 20.0);
  const auto mc = lc.sweep(tc, c.world, 10.0);
  const Eigen::Matrix3d ic = normalInformation(sweepInWorld(mc, tc, c.rig.lidar, 10.0));
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> ec(ic);
  EXPECT_GT(ec.eigenvalues()[0], 0.05 * ec.eigenvalues()[2]);
}

TEST(Lidar, DustAddsNearSpuriousReturns) {
  const Scenario s = makeScenario("dust");
  const Trajectory traj = makeScenarioTrajectory(s, "uav", 20.0);
  LidarModel dusty(s.rig.lidar, 1);
  LidarParams clean_p = s.rig.lidar;
  clean_p.dust_return_probability = 0.0;
  LidarModel clean(clean_p, 1);
  auto nearFraction = [](const superodom::Measurement& m) {
    int n = 0;
    for (size_t i = 0; i < m.cloud.size(); ++i) {
      const double r =
          V3(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]).norm();
      n += (r >= 0.5 && r <= 2.0) ? 1 : 0;
    }
    return static_cast<double>(n) / m.cloud.size();
  };
  const double fd = nearFraction(dusty.sweep(traj, s.world, 8.0));
  const double fc = nearFraction(clean.sweep(traj, s.world, 8.0));
  EXPECT_GT(fd - fc, 0.04);  // ~6% of rays return from the dust
  EXPECT_LT(fd - fc, 0.08);
}

// The dense models (`simulate --lidar hdl64|os128`): beam pattern, point counts indoors, the
// firing groups' times, and the wall still exact when each point is placed at its own time.
TEST(Lidar, DenseModelsScanPatternAndCounts) {
  const Scenario s = makeScenario("corridor");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 10.0);
  struct Expect {
    const char* name;
    int rings;
    int columns;
    double lo_deg, hi_deg;
    size_t min_points, max_points;
  };
  for (const Expect& e : {Expect{"hdl64", 64, 2083, -24.9, 2.0, 100000, 133312},
                          Expect{"os128", 128, 2048, -22.5, 22.5, 230000, 262144}}) {
    SCOPED_TRACE(e.name);
    const LidarParams p = lidarModel(e.name, s.rig.lidar);
    EXPECT_EQ(p.rings, e.rings);
    EXPECT_EQ(p.columns, e.columns);
    // The mounting is the scenario's, only the optics change.
    EXPECT_TRUE(p.T_B_L.translation.isApprox(s.rig.lidar.T_B_L.translation));
    LidarModel lidar(p, 3);
    EXPECT_NEAR(lidar.elevationRad(0) * 180.0 / M_PI, e.lo_deg, 1e-9);
    EXPECT_NEAR(lidar.elevationRad(e.rings - 1) * 180.0 / M_PI, e.hi_deg, 1e-9);
    for (int r = 1; r < e.rings; ++r) ASSERT_GT(lidar.elevationRad(r), lidar.elevationRad(r - 1));
    const auto m = lidar.sweep(traj, s.world, 4.0);
    // Indoors almost every ray returns (dropouts, grazing walls and min_range excepted).
    EXPECT_GE(m.cloud.size(), e.min_points);
    EXPECT_LE(m.cloud.size(), e.max_points);
    std::vector<int> per_ring(e.rings, 0);
    int64_t tmax = 0;
    for (size_t i = 0; i < m.cloud.size(); ++i) {
      ASSERT_LT(m.cloud.ring[i], e.rings);
      ++per_ring[m.cloud.ring[i]];
      tmax = std::max(tmax, m.cloud.time_offset[i]);
    }
    for (int r = 0; r < e.rings; ++r) EXPECT_GT(per_ring[r], e.columns / 2) << "ring " << r;
    EXPECT_LT(tmax, 100'000'000);
    EXPECT_GT(tmax, 99'000'000);
  }
  // Ouster: all beams of a column fire at once, so a column's points share one time.
  const LidarParams os = lidarModel("os128", s.rig.lidar);
  EXPECT_EQ(os.cloud_layout, "ouster");
  LidarModel lidar(os, 3);
  const auto m = lidar.sweep(traj, s.world, 4.0);
  std::set<int64_t> times(m.cloud.time_offset.begin(), m.cloud.time_offset.end());
  EXPECT_LE(times.size(), 2048u);
  EXPECT_GT(times.size(), 2000u);
  EXPECT_THROW(lidarModel("hdl32", s.rig.lidar), std::invalid_argument);
  try {
    lidarModel("hdl32", s.rig.lidar);
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("vlp16, hdl64, os128, mid360"), std::string::npos)
        << ex.what();
  }
}

// The VLP-16 default is the model "vlp16": naming it changes nothing.
TEST(Lidar, Vlp16ModelIsTheDefault) {
  const Scenario s = makeScenario("courtyard");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 10.0);
  LidarModel a(s.rig.lidar, 1), b(lidarModel("vlp16", s.rig.lidar), 1);
  const auto ma = a.sweep(traj, s.world, 5.0), mb = b.sweep(traj, s.world, 5.0);
  EXPECT_EQ(ma.cloud.xyz, mb.cloud.xyz);
  EXPECT_EQ(ma.cloud.time_offset, mb.cloud.time_offset);
}

// `simulate --lidar mid360`: 4 lasers firing in turn at 200 kHz, 20000 points per 10 Hz frame
// inside 360 x [-7, 52] deg; the pattern is non-repetitive (each frame looks elsewhere, the
// covered share of the field of view grows with integration time), and a moving sensor's points
// placed at their own times lie on the wall they hit.
TEST(Lidar, Mid360PatternIsNonRepetitiveOverItsFieldOfView) {
  const Scenario s = makeScenario("corridor");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 10.0);
  LidarParams p = lidarModel("mid360", s.rig.lidar);
  EXPECT_EQ(p.rings, 4);
  EXPECT_EQ(p.cloud_layout, "livox");
  EXPECT_EQ(p.scan_pattern, "livox");
  p.dropout_probability = 0.0;
  LidarModel lidar(p, 3);
  // Direction cells of 0.5 x 0.5 deg over the field of view (720 x 118 cells: a frame's 20000
  // points can fill at most 24 % of them).
  constexpr int kAz = 720, kEl = 118;
  std::vector<int> hits_first(kAz * kEl, 0), covered(kAz * kEl, 0);
  size_t covered_1 = 0, covered_10 = 0, in_first_too = 0, cells_second = 0;
  for (int k = 0; k < 10; ++k) {
    const auto m = lidar.sweep(traj, s.world, 3.0 + 0.1 * k);
    ASSERT_LE(m.cloud.size(), 20000u);
    EXPECT_GT(m.cloud.size(), 15000u);  // indoors nearly every ray returns
    std::vector<int> per_line(4, 0);
    std::vector<char> cell(kAz * kEl, 0);
    for (size_t i = 0; i < m.cloud.size(); ++i) {
      const double x = m.cloud.xyz[3 * i], y = m.cloud.xyz[3 * i + 1], z = m.cloud.xyz[3 * i + 2];
      const double el = std::atan2(z, std::hypot(x, y)) * 180.0 / M_PI;
      const double az = std::atan2(y, x) * 180.0 / M_PI + 180.0;
      ASSERT_GE(el, -7.0 - 1e-3);
      ASSERT_LE(el, 52.0 + 1e-3);
      ASSERT_LT(m.cloud.ring[i], 4);
      ++per_line[m.cloud.ring[i]];
      // Point j of the frame fires j * 5 us after the first; line = j mod 4.
      ASSERT_EQ(m.cloud.time_offset[i] % 5000, 0);
      ASSERT_EQ((m.cloud.time_offset[i] / 5000) % 4, m.cloud.ring[i]);
      ASSERT_LT(m.cloud.time_offset[i], 100'000'000);
      if (i > 0) {
        ASSERT_GT(m.cloud.time_offset[i], m.cloud.time_offset[i - 1]);
      }
      const int a = std::min(kAz - 1, static_cast<int>(az / 0.5));
      const int e = std::min(kEl - 1, std::max(0, static_cast<int>((el + 7.0) / 0.5)));
      cell[a * kEl + e] = 1;
    }
    for (int l = 0; l < 4; ++l) EXPECT_GT(per_line[l], 3500) << "line " << l;
    for (int c = 0; c < kAz * kEl; ++c) {
      if (k == 0) hits_first[c] = cell[c];
      if (k == 1 && cell[c]) ++cells_second, in_first_too += hits_first[c];
      covered[c] |= cell[c];
    }
    size_t n = 0;
    for (int c = 0; c < kAz * kEl; ++c) n += covered[c];
    if (k == 0) covered_1 = n;
    covered_10 = n;
  }
  // One frame leaves most cells empty; ten frames fill nearly all of them.
  EXPECT_LT(covered_1, 0.25 * kAz * kEl) << covered_1;
  EXPECT_GT(covered_10, 0.85 * kAz * kEl) << covered_10;
  // The second frame mostly looks where the first did not.
  EXPECT_LT(in_first_too, 0.3 * cells_second) << in_first_too << " of " << cells_second;

  // Motion distortion under a fast yaw (~3 rad/s): each point re-projected with the pose at its
  // own time is on the wall exactly; one pose for the whole frame is not.
  const World w = wallWorld(8.0);
  LidarParams q = lidarModel("mid360", LidarParams{});
  q.dropout_probability = 0.0;
  q.range_noise_sigma = 0.0;
  LidarModel fast(q, 1);
  RouteBuilder b(0.5, V3(0, 0, 0), 0.0, 0.0);
  b.turnBy(3.0, 3.0).hold(1.0);
  const Trajectory spin(UniformCubicBSpline(0.5, b.finish()), {}, 0.0, 1.0);
  const double t0 = 0.6;
  const auto m = fast.sweep(spin, w, t0);
  const auto pts = sweepInWorld(m, spin, q, t0);
  ASSERT_GT(pts.size(), 2000u);
  double worst_exact = 0, worst_single = 0;
  const TrajectoryState s0 = spin.evaluate(t0);
  for (size_t i = 0; i < pts.size(); ++i) {
    worst_exact = std::max(worst_exact, std::abs(pts[i].x() - 8.0));
    const V3 x_L(m.cloud.xyz[3 * i], m.cloud.xyz[3 * i + 1], m.cloud.xyz[3 * i + 2]);
    const V3 single = s0.p_W + s0.R_W_B * (q.T_B_L.translation + x_L);
    worst_single = std::max(worst_single, std::abs(single.x() - 8.0));
  }
  EXPECT_LT(worst_exact, 1e-4);
  EXPECT_GT(worst_single, 0.5);
}
