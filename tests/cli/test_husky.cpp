// The real Husky drive end to end through the CLI (configs/husky.json: IMU + wheel, GPS not
// fused), scored against the drive's own GPS track with position-and-yaw alignment in the
// horizontal plane (the receiver's altitude is unusable).
//
// Measured on this machine (session 2): 2.73 m horizontal ATE rmse; dead reckoning with the raw
// gyro yaw rate and the wheel speed gives 3.14 m; before the gauge anchor and the data-derived
// calibration in husky.json the estimator gave 10.6 m. The bound below guards that figure; the
// issue's target (2.0 m) is not reached yet.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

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
  const auto [rc2, out2] = sh("gnss-track " + kData +
                              "/robot_localization_husky_test1/test1.bag --topic /fix --out " +
                              (dir / "gps.tum").string());
  ASSERT_EQ(rc2, 0) << out2;
  const auto [rc3, js] = sh("eval --est " + (dir / "keyframes.tum").string() + " --gt " +
                            (dir / "gps.tum").string() +
                            " --align posyaw --horizontal --max-time-diff 0.1 --json");
  ASSERT_EQ(rc3, 0) << js;
  const auto j = nlohmann::json::parse(js);
  const double ate = j["ate"]["translation_m"]["rmse"].get<double>();
  std::cout << "husky.json horizontal ATE vs GPS track: " << ate << " m over "
            << j["matched"].get<int>() << " fixes\n";
  EXPECT_GT(j["matched"].get<int>(), 900);
  EXPECT_LT(ate, 3.2);
}

}  // namespace
