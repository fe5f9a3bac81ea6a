// The real Husky drive end to end through the CLI (configs/husky.json: IMU + wheel, GPS not
// fused), scored against the drive's own GPS track with position-and-yaw alignment in the
// horizontal plane (the receiver's altitude is unusable).
//
// Measured on this machine (session 4): 2.52 m horizontal ATE rmse with the wheel speed_scale 0.97
// (2.74 m without it); dead reckoning with the raw gyro yaw rate and the wheel speed gives 3.04 m.
// The bound below guards that figure with margin; the target (2.0 m) is not reached: the
// GPS reference itself is ~0.9 m off a rigid 15 s stretch of dead reckoning (docs/husky.md).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/io/trajectory_io.h"
#include "report_checks.h"
#include "run_command.h"

namespace {

namespace fs = std::filesystem;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kSrc = std::string(SUPERODOM_SOURCE_DIR);
const std::string kData = kSrc + "/../shared/data";

std::pair<int, std::string> sh(const std::string& args) {
  const auto r = superodom::test::runCommand("SUPERODOM_DATA='" + kData + "' " + kBin + " " + args);
  return {r.status, r.output};
}

TEST(HuskyDrive, WheelInertialHorizontalAteAgainstGpsTrack) {
  const fs::path dir = fs::path(::testing::TempDir()) / "superodom_husky_wheel";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto [rc, out] = sh("run " + kSrc + "/configs/husky.json --quiet --out " + dir.string());
  ASSERT_EQ(rc, 0) << out;
  // Every factor of the drive ends accepted or rejected by a reason.
  EXPECT_EQ(superodom::test::expectFactorCountsAddUp(
                superodom::test::readReport((dir / "report.json").string())),
            1);
  const auto [rc2, out2] =
      sh("gnss-track " + kData + "/robot_localization_husky_test1/test1.bag --topic /fix --out " +
         (dir / "gps.tum").string());
  ASSERT_EQ(rc2, 0) << out2;
  const auto [rc3, js] =
      sh("eval --est " + (dir / "keyframes.tum").string() + " --gt " + (dir / "gps.tum").string() +
         " --align posyaw --horizontal --max-time-diff 0.1 --json");
  ASSERT_EQ(rc3, 0) << js;
  const auto j = nlohmann::json::parse(js);
  const double ate = j["ate"]["translation_m"]["rmse"].get<double>();
  std::cout << "husky.json horizontal ATE vs GPS track: " << ate << " m over "
            << j["matched"].get<int>() << " fixes\n";
  EXPECT_GT(j["matched"].get<int>(), 900);
  EXPECT_LT(ate, 2.8);
}

// Horizontal error of trajectory_enu.tum against the GPS track, split at the given times
// (seconds after the first fix): rmse per interval and the error at `at_s`.
struct EnuErrors {
  std::vector<double> rmse;  // per interval [edges[i], edges[i+1])
  double at = -1.0;          // error at the estimate nearest to at_s [m]
  size_t matched = 0;
};

EnuErrors enuErrors(const fs::path& est_file, const fs::path& gps_file,
                    const std::vector<double>& edges, double at_s) {
  const auto est = superodom::readTumTrajectory(est_file.string());
  const auto gps = superodom::readTumTrajectory(gps_file.string());
  EnuErrors e;
  e.rmse.assign(edges.size() - 1, 0.0);
  std::vector<size_t> count(edges.size() - 1, 0);
  if (gps.size() < 2) return e;
  double best_dt = 1e9;
  size_t j = 1;
  for (const auto& x : est) {
    if (x.t < gps.front().t || x.t > gps.back().t) continue;
    while (j + 1 < gps.size() && gps[j].t < x.t) ++j;
    const auto &a = gps[j - 1], &b = gps[j];
    const double u =
        b.t > a.t ? static_cast<double>(x.t - a.t) / static_cast<double>(b.t - a.t) : 0.0;
    const Eigen::Vector3d d = x.p - (a.p + u * (b.p - a.p));
    const double err = std::hypot(d.x(), d.y());
    const double rel = 1e-9 * static_cast<double>(x.t - gps.front().t);
    ++e.matched;
    if (std::abs(rel - at_s) < best_dt) best_dt = std::abs(rel - at_s), e.at = err;
    for (size_t k = 0; k + 1 < edges.size(); ++k) {
      if (rel >= edges[k] && rel < edges[k + 1]) e.rmse[k] += err * err, ++count[k];
    }
  }
  for (size_t k = 0; k < e.rmse.size(); ++k) {
    e.rmse[k] = count[k] ? std::sqrt(e.rmse[k] / count[k]) : -1.0;
  }
  return e;
}

// configs/husky_gps.json (IMU + wheel + GPS), trajectory_enu.tum against the GPS track with no
// alignment, and again with the fixes of 60 s in the middle of the drive withheld by the gps
// plugin's outage parameters. Measured (session 4): 1.12 m over the drive; with the outage the
// error at its end is 9.2 m (the fused heading at the outage start is ~0.19 rad off the GPS
// course, docs/husky.md) and the error after the fixes return is back to the no-outage level.
TEST(HuskyDrive, GpsFusedEnuAteAndOutageRecovery) {
  const fs::path dir = fs::path(::testing::TempDir()) / "superodom_husky_gps";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto [rc0, out0] =
      sh("gnss-track " + kData + "/robot_localization_husky_test1/test1.bag --topic /fix --out " +
         (dir / "gps.tum").string());
  ASSERT_EQ(rc0, 0) << out0;
  // The outage variant: the same deployment with outage_start_s / outage_end_s set.
  nlohmann::json d;
  {
    std::ifstream in(kSrc + "/configs/husky_gps.json");
    d = nlohmann::json::parse(in);
  }
  for (auto& p : d["plugins"]) {
    if (p["name"] == "gps") {
      p["params"]["outage_start_s"] = 167.6;
      p["params"]["outage_end_s"] = 227.6;
    }
  }
  {
    std::ofstream out(dir / "husky_gps_outage.json");
    out << d.dump(2);
  }
  const auto [rc1, out1] =
      sh("run " + kSrc + "/configs/husky_gps.json --quiet --out " + (dir / "full").string());
  ASSERT_EQ(rc1, 0) << out1;
  const auto [rc2, out2] = sh("run " + (dir / "husky_gps_outage.json").string() +
                              " --quiet --out " + (dir / "outage").string());
  ASSERT_EQ(rc2, 0) << out2;

  const std::vector<double> edges = {0.0, 167.6, 227.6, 257.6, 1e9};
  const EnuErrors full = enuErrors(dir / "full/trajectory_enu.tum", dir / "gps.tum", {0.0, 1e9}, 0);
  const EnuErrors cut = enuErrors(dir / "outage/trajectory_enu.tum", dir / "gps.tum", edges, 227.6);
  std::cout << "husky_gps.json ENU horizontal rmse " << full.rmse[0] << " m over " << full.matched
            << " poses; outage run: before " << cut.rmse[0] << ", during " << cut.rmse[1]
            << ", 30 s after " << cut.rmse[2] << ", later " << cut.rmse[3]
            << " m; at the outage end " << cut.at << " m\n";
  EXPECT_GT(full.matched, 4000u);
  EXPECT_LT(full.rmse[0], 1.2);  // issue #6's target
  // Converges back: once the fixes return, the error falls to the no-outage level.
  EXPECT_LT(cut.rmse[3], 1.5);
  EXPECT_LT(cut.rmse[3], 0.5 * cut.rmse[1]);
}

}  // namespace
