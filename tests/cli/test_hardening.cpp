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

Json readJson(const std::string& path) {
  std::ifstream in(path);
  return Json::parse(in);  // throws (failing the test) on invalid JSON or invalid UTF-8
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
  const Json report = readJson(dir + "/out/report.json");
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

}  // namespace
