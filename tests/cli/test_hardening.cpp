// Hostile and careless inputs against the superodom CLI (issue: hardening): each bad input gets
// one clear error or a counted, logged event, and the outputs that are written stay consistent.
// Bad inputs are built here: test plugins against the SDK, bags rewritten from simulated ones,
// files cut or flipped.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "report_checks.h"
#include "run_command.h"

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using Result = superodom::test::CommandResult;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kTestPlugins = std::string(SUPERODOM_BINARY_DIR) + "/lib/superodom/test_plugins";
const std::string kData = std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data";

Result run(const std::string& args) {
  return superodom::test::runCommand("SUPERODOM_DATA='" + kData + "' " + kBin + " " + args);
}

std::string tempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("superodom_hardening_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

std::string writeFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// 12 s of the real EuRoC IMU with `plugins_json` (a JSON array body).
std::string eurocDeployment(const std::string& plugins_json) {
  return R"({
  "name": "hardening",
  "source": {"type": "euroc", "path": "${SUPERODOM_DATA}/euroc_v1_01_micro_kimera",
             "topics": {"imu0": "imu"}, "duration_s": 12},
  "imu": {"sensor": "imu",
          "noise": {"gyro_noise_density": 1.6968e-4, "acc_noise_density": 2.0e-3,
                    "gyro_random_walk": 1.9393e-5, "acc_random_walk": 3.0e-3}},
  "plugins": [)" +
         plugins_json + R"(]
})";
}

std::string zuptPlugin() {
  return R"({"name": "zupt", "library": ")" + kTestPlugins +
         R"(/libsuperodom_zupt.so", "inputs": ["imu"], "params": {}})";
}

// --- plugin text ------------------------------------------------------------------------------

// A plugin whose err buffers have no NUL and whose logs / health reasons are invalid UTF-8: the
// run reports its failures and writes a report.json that is valid JSON (it aborted before).
TEST(Hardening, PluginErrorTextWithoutNulOrValidUtf8ReachesTheReportSafely) {
  const std::string dir = tempDir("plugin_text");
  const std::string cfg =
      writeFile(dir, "d.json",
                eurocDeployment(zuptPlugin() + R"(, {"name": "text", "library": ")" + kTestPlugins +
                                R"(/libsuperodom_unterminated_text.so", "inputs": ["imu"]})"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output.substr(0, 2000);
  const Json report = superodom::test::readReport(dir + "/out/report.json");
  const std::string text = report.dump();
  EXPECT_NE(text.find("measurement failed"), std::string::npos);
  EXPECT_NE(text.find("not NUL-terminated within 2048 bytes"), std::string::npos);

  // A create failure of the same kind is one bounded line naming the plugin.
  const std::string bad =
      writeFile(dir, "bad.json",
                eurocDeployment(R"({"name": "text", "library": ")" + kTestPlugins +
                                R"(/libsuperodom_unterminated_text.so", "inputs": ["imu"],
                          "params": {"fail": "create"}})"));
  const Result c = run("run " + bad + " --out " + dir + "/bad --quiet");
  EXPECT_NE(c.status, 0);
  EXPECT_NE(c.output.find("plugin 'text'"), std::string::npos) << c.output.substr(0, 500);
  EXPECT_NE(c.output.find("not NUL-terminated"), std::string::npos) << c.output.substr(0, 500);
  EXPECT_LT(c.output.size(), 8000u);
  EXPECT_FALSE(fs::exists(dir + "/bad/report.json"));
}

// --- factor bookkeeping -----------------------------------------------------------------------

std::string extremeFactorPlugin(const std::string& params) {
  return R"({"name": "extreme", "library": ")" + kTestPlugins +
         R"(/libsuperodom_extreme_factor.so", "inputs": ["imu"], "params": )" + params + "}";
}

// Factors whose t1 is 0.5 s ahead of the IMU sample that triggered them: the last 0.5 s of
// them end after the input. Each must still end accepted or rejected ("after_input_end").
TEST(Hardening, FactorsEndingAfterTheInputAreCountedAsRejected) {
  const std::string dir = tempDir("after_end");
  const std::string cfg =
      writeFile(dir, "d.json",
                eurocDeployment(zuptPlugin() + ", " + extremeFactorPlugin("{\"ahead_s\": 0.5}")));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  const Json report = superodom::test::readReport(dir + "/out/report.json");
  EXPECT_EQ(superodom::test::expectFactorCountsAddUp(report), 2);
  const Json& c = report["factors"]["extreme"];
  EXPECT_GT(c["submitted"].get<int>(), 100) << c.dump();
  // 0.5 s at one factor per 0.1 s: the last 5 (or 4, depending on where the input ends).
  const int after_end = c["rejected_by_reason"].value("after_input_end", 0);
  EXPECT_GE(after_end, 4) << c.dump();
  EXPECT_LE(after_end, 6) << c.dump();
}

// Finite, SPD, absurd covariances are refused by the host's validation with a clear reason and
// never reach the solve (which aborted before, blaming the IMU factor).
TEST(Hardening, AbsurdCovariancesAreRejectedAsInvalid) {
  const std::string dir = tempDir("absurd_cov");
  for (const std::string var : {"1e-300", "1e300"}) {
    const std::string cfg = writeFile(
        dir, "d.json",
        eurocDeployment(zuptPlugin() + ", " + extremeFactorPlugin("{\"variance\": " + var + "}")));
    const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
    ASSERT_EQ(r.status, 0) << var << "\n" << r.output;
    const Json report = superodom::test::readReport(dir + "/out/report.json");
    superodom::test::expectFactorCountsAddUp(report);
    const Json& c = report["factors"]["extreme"];
    EXPECT_EQ(c["accepted"].get<int>(), 0) << c.dump();
    EXPECT_EQ(c["rejected_by_reason"].value("invalid", 0), c["submitted"].get<int>()) << c.dump();
    EXPECT_NE(report.dump().find("outside the physical range"), std::string::npos) << var;
  }
}

// The identity on real runs of the in-tree plugins: LiDAR + visual (sim_full) and wheel
// (sim_wheel) on one simulated drive. (The Husky drive's wheel run checks it in test_husky.)
TEST(Hardening, FactorCountsAddUpOnSimulatedRuns) {
  const std::string dir = tempDir("counts");
  const Result sim = run("simulate --scenario courtyard --duration 6 --seed 2 --no-gnss --out " +
                         dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
  int plugins = 0;
  for (const std::string cfg : {"sim_full", "sim_wheel"}) {
    const Result r = run("run " + std::string(SUPERODOM_SOURCE_DIR) + "/configs/" + cfg +
                         ".json --input " + dir + "/sim.bag --out " + dir + "/" + cfg + " --quiet");
    ASSERT_EQ(r.status, 0) << cfg << "\n" << r.output;
    plugins += superodom::test::expectFactorCountsAddUp(
        superodom::test::readReport(dir + "/" + cfg + "/report.json"));
  }
  EXPECT_EQ(plugins, 3);
}

}  // namespace
