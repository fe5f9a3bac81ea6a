// Bad sweeps amid good ones: a sweep with zero points, one with every point inside min_range,
// one of NaN points, one of 2 million points, and one whose per-point times run backwards.
// Each is processed without an exception: the unusable ones give no factor and a reason, the
// usable ones (2 M points, times backwards) a factor as accurate as the clean sweep's, and the
// good sweeps after each one register again. Simulated courtyard walk, seed 1.
#include "bench/bm_lidar_sim.h"
#include "lidar_odometry.h"
#include "lidar_params.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

namespace superodom::lidar {
namespace {

namespace sb = simbench;

struct Fixture {
  sim::Scenario s = sim::makeScenario("courtyard");
  sim::Trajectory traj = sim::makeScenarioTrajectory(s, s.default_motion, 20.0);
  sim::LidarModel lidar{s.rig.lidar, 1};
  Pose T_B_L = sb::toPose(s.rig.lidar.T_B_L);
  PosePredictor predict = [this](sod_time_ns t, PredictedPose* out) {
    return sb::predictFromTruth(traj, t, out);
  };
  ScanInput sweepAt(double t) { return sb::toScanInput(lidar.sweep(traj, s.world, t)); }
  // Translation error [m] of a relative pose against the truth between the two scan stamps.
  double error(const ScanOutput& o, double t0, double t1) {
    const Pose truth = sb::truthPose(traj, t0).inverse() * sb::truthPose(traj, t1);
    return (o.T_B0_B1.t - truth.t).norm();
  }
};

TEST(LidarBadSweeps, EachIsHandledAndTheFollowingSweepsRegister) {
  Fixture f;
  LidarOdometry warm(LidarParams{}, f.T_B_L);
  for (int k = 0; k < 10; ++k) warm.process(f.sweepAt(8.0 + 0.1 * k), f.predict);
  const ScanInput clean = f.sweepAt(9.0);
  const double clean_error = [&] {
    LidarOdometry o = warm;
    const ScanOutput out = o.process(clean, f.predict);
    EXPECT_TRUE(out.has_factor) << out.problem;
    return f.error(out, 8.9, 9.0);
  }();
  EXPECT_LT(clean_error, 0.02);

  struct Case {
    std::string name;
    std::function<ScanInput()> make;
    bool usable;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<Case> cases = {
      {"zero points",
       [&] {
         ScanInput s = clean;
         s.points.clear();
         s.time_offset.clear();
         return s;
       },
       false},
      {"all inside min_range",
       [&] {
         ScanInput s = clean;
         for (auto& p : s.points) p = p.normalized() * 0.05;
         return s;
       },
       false},
      {"all NaN",
       [&] {
         ScanInput s = clean;
         for (auto& p : s.points) p = Vec3(nan, nan, nan);
         return s;
       },
       false},
      {"2 million points",
       [&] {
         // The sweep 72 times over, each copy shifted by < 1 mm (deterministic), the times kept.
         ScanInput s = clean;
         s.points.reserve(72 * clean.points.size());
         s.time_offset.reserve(72 * clean.points.size());
         for (int c = 1; c < 72; ++c) {
           const Vec3 d(1e-5 * (c % 7), 1e-5 * (c % 5), 1e-5 * (c % 3));
           for (size_t i = 0; i < clean.points.size(); ++i) {
             s.points.push_back(clean.points[i] + d);
             s.time_offset.push_back(clean.time_offset[i]);
           }
         }
         EXPECT_GE(s.points.size(), 2000000u);
         return s;
       },
       true},
      {"times backwards",
       [&] {
         // The same returns listed from the last fired to the first (a sensor spinning the
         // other way, or a driver that writes its columns in reverse): the times decrease along
         // the sweep, but each point keeps its own.
         ScanInput s = clean;
         std::reverse(s.points.begin(), s.points.end());
         std::reverse(s.time_offset.begin(), s.time_offset.end());
         return s;
       },
       true},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    LidarOdometry o = warm;
    ScanOutput bad;
    ASSERT_NO_THROW(bad = o.process(c.make(), f.predict));
    std::cout << c.name << ": "
              << (bad.has_factor ? "factor, error " + std::to_string(f.error(bad, 8.9, 9.0)) + " m"
                                 : "no factor: " + bad.problem)
              << " (clean sweep: error " << clean_error << " m)\n";
    if (c.usable) {
      EXPECT_TRUE(bad.has_factor) << bad.problem;
      EXPECT_LT(f.error(bad, 8.9, 9.0), 2.0 * clean_error + 0.005);
    } else {
      EXPECT_FALSE(bad.has_factor);
      EXPECT_EQ(bad.problem.rfind("no usable point: ", 0), 0u) << bad.problem;
    }
    // The good sweeps after it register again (relative to the last scan that registered).
    for (int k = 1; k <= 3; ++k) {
      const double t = 9.0 + 0.1 * k;
      const ScanOutput out = o.process(f.sweepAt(t), f.predict);
      EXPECT_TRUE(out.has_factor) << "sweep " << k << " after: " << out.problem;
    }
  }
}

}  // namespace
}  // namespace superodom::lidar
