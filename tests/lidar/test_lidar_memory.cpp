// Memory stays bounded on a long run (issue: "memory stays flat (within 10%) between minute 2 and
// minute 10 of a long simulated run").
//
// How: the LiDAR pipeline (LidarOdometry::process, exactly what the plugin runs per sweep) is
// driven in-process for 10 simulated minutes with VLP-16 sweeps ray-cast on the fly by core/sim
// (no bag) along a 1.3 km street that the body walks down at 2 m/s without ever coming back, so
// without the far-voxel drop the map would grow the whole time. One sweep per simulated second is
// processed (the map's content depends on the ground covered, not on the sweep rate; 600
// pipeline calls keep the test near a minute). Poses come from the truth with an IMU-like error
// (bench/bm_lidar_sim.h). At every simulated minute the test reads the process's resident set
// (/proc/self/statm, pages x page size) and the map's own counts (points, voxels, octree nodes,
// heap bytes of its containers), prints them, and requires every sample from minute 2 to minute
// 10 to be within 10% of the minute-2 sample.
#include "bench/bm_lidar_sim.h"
#include "core/sim/scenario.h"
#include "core/sim/sensors.h"
#include "core/sim/trajectory.h"
#include "core/sim/world.h"
#include "lidar_odometry.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace superodom {
namespace lidar {
namespace {

constexpr double kSpeed = 2.0;          // [m/s]
constexpr double kDurationS = 600.0;    // 10 simulated minutes after the static start
constexpr double kStreetLength = 1300;  // [m], kSpeed * kDurationS plus margin

// A long street along +x: paved ground, building blocks of varying length, depth and height on
// both sides with gaps between them, lamp posts and parked boxes, all laid out deterministically.
sim::World makeStreet() {
  sim::World w;
  sim::Material paving{"paving", {sim::Texture::Kind::kChecker, 0.45, 0.3, 0.8, 1}, 0.3};
  sim::Material facade{"facade", {sim::Texture::Kind::kBrick, 0.5, 0.6, 0.45, 2}, 0.45};
  sim::Material metal{"metal", {sim::Texture::Kind::kConstant, 0.4, 0.0, 1.0, 3}, 0.7};
  const int ground = w.addMaterial(paving), wall = w.addMaterial(facade),
            post = w.addMaterial(metal);
  w.addBox({-60, -40, -0.3}, {kStreetLength + 60, 40, 0.0}, ground);
  for (int side = -1; side <= 1; side += 2) {
    double x = -50.0;
    for (int i = 0; x < kStreetLength + 50; ++i) {
      // Pseudo-random but fixed block sizes from a small integer hash of (side, i).
      const unsigned hsh = static_cast<unsigned>(i * 2654435761u) ^ (side > 0 ? 0x9e37u : 0x7f4au);
      const double len = 12.0 + (hsh % 19), gap = 3.0 + (hsh >> 5) % 6;
      const double front = 9.0 + ((hsh >> 9) % 4), height = 6.0 + ((hsh >> 12) % 15);
      const double y0 = side > 0 ? front : -front - 10.0, y1 = side > 0 ? front + 10.0 : -front;
      w.addBox({x, y0, 0.0}, {x + len, y1, height}, wall);
      x += len + gap;
    }
  }
  for (double x = -40.0; x < kStreetLength + 40; x += 15.0) {
    w.addCylinder({x, 6.5}, 0.15, 0.0, 5.0, post);
    w.addCylinder({x + 7.5, -6.5}, 0.15, 0.0, 5.0, post);
    if (static_cast<int>(x) % 45 == 5) w.addBox({x + 2, 3.5, 0.0}, {x + 6.5, 5.3, 1.5}, post);
  }
  w.build();
  return w;
}

struct MemorySample {
  double minute;
  double rss_mb;
  size_t map_points, map_voxels, map_nodes;
  double map_mb;
};

double residentMegabytes() {
  std::ifstream statm("/proc/self/statm");
  long size_pages = 0, resident_pages = 0;
  if (!(statm >> size_pages >> resident_pages))
    throw std::runtime_error("cannot read /proc/self/statm");
  return static_cast<double>(resident_pages) * static_cast<double>(sysconf(_SC_PAGESIZE)) / 1e6;
}

TEST(LidarMemory, FlatBetweenMinuteTwoAndMinuteTen) {
  const sim::World world = makeStreet();
  sim::RouteBuilder route(0.5, Eigen::Vector3d(0.0, 0.0, 1.3), 0.0, sim::kStaticStartS);
  route.moveTo(Eigen::Vector3d(kSpeed * (kDurationS + 5.0), 0.0, 1.3), kSpeed);
  route.hold(2.0);
  const sim::Trajectory traj = sim::makeWalkTrajectory(route, sim::kStaticStartS);
  ASSERT_GT(traj.duration(), sim::kStaticStartS + kDurationS);

  const sim::LidarParams lidar_params = sim::makeScenario("corridor").rig.lidar;  // VLP-16 rig
  sim::LidarModel lidar(lidar_params, 1);
  const Pose T_B_L = simbench::toPose(lidar_params.T_B_L);
  const PosePredictor predict = [&traj](sod_time_ns t, PredictedPose* out) {
    return simbench::predictFromTruth(traj, t, out);
  };
  LidarOdometry odometry(LidarParams{}, T_B_L);  // defaults: map_radius 150 m

  std::vector<MemorySample> samples;
  int factors = 0, scans = 0;
  for (int second = 0; second <= static_cast<int>(kDurationS); ++second) {
    const double t = sim::kStaticStartS + second;
    const ScanOutput out =
        odometry.process(simbench::toScanInput(lidar.sweep(traj, world, t)), predict);
    ++scans;
    factors += out.has_factor;
    if (second % 60 == 0) {
      const DynamicOctreeMap& map = odometry.map();
      samples.push_back({second / 60.0, residentMegabytes(), map.numPoints(), map.numVoxels(),
                         map.numNodes(), static_cast<double>(map.memoryBytes()) / 1e6});
      const auto& s = samples.back();
      std::printf("minute %4.1f: RSS %7.1f MB, map %7zu points %6zu voxels %7zu nodes %6.2f MB\n",
                  s.minute, s.rss_mb, s.map_points, s.map_voxels, s.map_nodes, s.map_mb);
    }
  }
  // The scan matching must have run (a map of garbage would not prove anything).
  EXPECT_GT(factors, scans * 9 / 10);
  ASSERT_EQ(samples.size(), 11u);
  const MemorySample& ref = samples[2];
  for (size_t i = 3; i < samples.size(); ++i) {
    const MemorySample& s = samples[i];
    EXPECT_NEAR(s.rss_mb, ref.rss_mb, 0.10 * ref.rss_mb) << "minute " << s.minute;
    EXPECT_NEAR(s.map_mb, ref.map_mb, 0.10 * ref.map_mb) << "minute " << s.minute;
    EXPECT_NEAR(static_cast<double>(s.map_points), static_cast<double>(ref.map_points),
                0.10 * static_cast<double>(ref.map_points))
        << "minute " << s.minute;
  }
  // The map covers the last map_radius of the street only: far less than the ground walked.
  const double walked = kSpeed * kDurationS;
  EXPECT_GT(walked, 5.0 * odometry.params().map_radius);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
