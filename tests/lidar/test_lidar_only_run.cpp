// configs/sim_lidar_only.json end to end through the CLI (simulate, run, eval): the LOAM-like
// baseline, where the IMU only deskews and seeds the scan matching, stands on its own in the two
// scenes where it used to diverge. Bounds measured on these seeds (plugins/lidar/README.md,
// "Motion prior"), with margin; the failure they guard against is metres to kilometres.
#include "../cli/run_command.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using superodom::test::runCommand;

namespace {

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kCfg = std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_lidar_only.json";

std::string tempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("superodom_lidar_only_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

struct RunFigures {
  double ate_rmse = -1;        // [m], SE(3)-aligned
  double max_gap = -1;         // longest interval between keyframes [s]
  double first = 0, last = 0;  // first and last keyframe stamps [s]
  int keyframes = 0;
};

RunFigures simulateAndRun(const std::string& scenario, int seed, double duration) {
  RunFigures f;
  const std::string dir = tempDir(scenario);
  const auto sim = runCommand(kBin + " simulate --scenario " + scenario + " --duration " +
                              std::to_string(duration) + " --seed " + std::to_string(seed) +
                              " --no-camera --no-gnss --no-wheel --out " + dir + "/b.bag --gt " +
                              dir + "/gt.tum");
  EXPECT_EQ(sim.status, 0) << sim.output;
  const auto run =
      runCommand(kBin + " run " + kCfg + " --input " + dir + "/b.bag --out " + dir + "/o --quiet");
  EXPECT_EQ(run.status, 0) << run.output;
  const auto ev = runCommand(kBin + " eval --est " + dir + "/o/trajectory.tum --gt " + dir +
                             "/gt.tum --align se3");
  EXPECT_EQ(ev.status, 0) << ev.output;
  std::istringstream lines(ev.output);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("ATE trans [m]", 0) == 0) f.ate_rmse = std::stod(line.substr(13));
  std::ifstream kf(dir + "/o/keyframes.tum");
  double prev = -1;
  for (std::string line; std::getline(kf, line);) {
    if (line.empty() || line[0] == '#') continue;
    const double t = std::stod(line);
    if (prev >= 0) f.max_gap = std::max(f.max_gap, t - prev);
    if (f.keyframes == 0) f.first = t;
    f.last = t;
    prev = t;
    ++f.keyframes;
  }
  return f;
}

// Stairwell: with the host's prior (the config before the engine's motion prior) this run ended
// at 3.88 m ATE with 24 factors gated (30 s: 54 m); now 0.069 m.
TEST(LidarOnly, StairwellDoesNotDivergeAndKeepsKeyframes) {
  const RunFigures f = simulateAndRun("stairwell", 7001, 10.0);
  std::cout << "stairwell 10 s seed 7001: ATE " << f.ate_rmse << " m, " << f.keyframes
            << " keyframes, longest gap " << f.max_gap << " s\n";
  EXPECT_GT(f.ate_rmse, 0.0);
  EXPECT_LT(f.ate_rmse, 0.2);
  EXPECT_LE(f.max_gap, 1.0);
  EXPECT_GT(f.last - f.first, 7.5);  // keyframes up to the end (the window holds the last ones)
}

// Corridor: with the host's prior this run ended 348 m off, its last keyframe at 4.8 s (factors
// gated from 2.8 s on, the guess off the map from 5 s; 30 s: 1570 m, KISS-ICP 9.8 m); now
// 0.120 m.
TEST(LidarOnly, CorridorDoesNotDivergeAndKeepsKeyframes) {
  const RunFigures f = simulateAndRun("corridor", 7001, 10.0);
  std::cout << "corridor 10 s seed 7001: ATE " << f.ate_rmse << " m, " << f.keyframes
            << " keyframes, longest gap " << f.max_gap << " s\n";
  EXPECT_GT(f.ate_rmse, 0.0);
  EXPECT_LT(f.ate_rmse, 0.4);
  EXPECT_LE(f.max_gap, 1.0);
  EXPECT_GT(f.last - f.first, 7.5);
}

}  // namespace
