// The superodom CLI as a user meets it: exit codes, one-line errors naming the JSON path, plugin
// errors, and runs that leave no partial output behind.
#include <gtest/gtest.h>
#include <superodom/plugin_abi.h>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "run_command.h"

namespace {

namespace fs = std::filesystem;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kTestPlugins = std::string(SUPERODOM_BINARY_DIR) + "/lib/superodom/test_plugins";
const std::string kData = std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data";

using Result = superodom::test::CommandResult;

Result run(const std::string& args) {
  return superodom::test::runCommand("SUPERODOM_DATA='" + kData + "' " + kBin + " " + args);
}

std::string tempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("superodom_cli_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

std::string writeFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// A small, valid deployment: 12 s of the real EuRoC IMU with the example ZUPT plugin.
std::string eurocZupt(const std::string& extra_plugin_fields = "",
                      const std::string& noise_key = "gyro_noise_density") {
  return R"({
  "name": "cli-test",
  "source": {"type": "euroc", "path": "${SUPERODOM_DATA}/euroc_v1_01_micro_kimera",
             "topics": {"imu0": "imu"}, "duration_s": 12},
  "imu": {"sensor": "imu",
          "noise": {")" +
         noise_key + R"(": 1.6968e-4, "acc_noise_density": 2.0e-3,
                    "gyro_random_walk": 1.9393e-5, "acc_random_walk": 3.0e-3}},
  "plugins": [{"name": "zupt", "library": ")" +
         kTestPlugins + R"(/libsuperodom_zupt.so",
               "inputs": ["imu"], "params": {}, "weighting": {"gate_sigmas": 5})" +
         extra_plugin_fields + R"(}]
})";
}

// A simulated ground-robot drive (IMU + wheel) written through `superodom simulate` into a
// folder of the calling test's own: ctest runs test cases as parallel processes.
std::string simulatedWheelDeployment(const std::string& name) {
  const std::string dir = tempDir("sim_" + name);
  const Result sim =
      run("simulate --scenario courtyard --duration 12 --seed 3 --no-camera "
          "--no-lidar --no-gnss --out " +
          dir + "/sim.bag --gt " + dir + "/gt.tum");
  if (sim.status != 0) throw std::runtime_error("simulate failed: " + sim.output);
  return writeFile(dir, "sim_wheel.json", R"({
  "name": "sim-wheel",
  "source": {"type": "rosbag", "path": "sim.bag",
             "topics": {"/imu/data": "imu", "/wheel/odom": "wheel"}},
  "imu": {"sensor": "imu",
          "noise": {"gyro_noise_density": 1.75e-4, "acc_noise_density": 5.9e-4,
                    "gyro_random_walk": 2e-5, "acc_random_walk": 1e-4}},
  "sensors": {"wheel": {"T_B_S": {"translation": [-0.1, 0, -0.3], "rotation_xyzw": [0, 0, 0, 1]}}},
  "plugins": [{"name": "wheel", "library": "wheel", "inputs": ["wheel"],
               "weighting": {"gate_sigmas": 6}}]
})");
}

int acceptedIn(const std::string& report_path) {
  std::ifstream in(report_path);
  std::string report((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t at = report.find("\"accepted\": ");
  return at == std::string::npos ? -1 : std::stoi(report.substr(at + 12));
}

TEST(Cli, VersionAndHelp) {
  Result r = run("--version");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("plugin ABI 1."), std::string::npos) << r.output;
  r = run("--help");
  EXPECT_EQ(r.status, 0);
  for (const char* sub : {"plugins", "validate", "run", "plugin-check"})
    EXPECT_NE(r.output.find(sub), std::string::npos) << sub;
  r = run("no-such-command");
  EXPECT_NE(r.status, 0);
}

TEST(Cli, PluginsListsInTreePluginsWithAbi) {
  const Result r = run("plugins");
  EXPECT_EQ(r.status, 0) << r.output;
  for (const char* id : {"lidar", "wheel", "gps"}) {
    const std::string lib =
        std::string(SUPERODOM_BINARY_DIR) + "/lib/superodom/plugins/libsuperodom_" + id + ".so";
    if (!fs::exists(lib)) continue;  // a plugin not built in this tree
    EXPECT_NE(r.output.find(std::string("\n") + id + " "), std::string::npos) << r.output;
  }
  const std::string abi = " " + std::to_string(SOD_ABI_VERSION_MAJOR) + "." +
                          std::to_string(SOD_ABI_VERSION_MINOR) + " ";
  EXPECT_NE(r.output.find(abi), std::string::npos) << r.output;
}

TEST(Cli, MisspeltKeyNamesTheJsonPath) {
  const std::string dir = tempDir("typo");
  const Result r = run("validate " + writeFile(dir, "d.json", eurocZupt("", "gyro_noise_densty")));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("/imu/noise/gyro_noise_densty"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("(unknown key) a misspelling"), std::string::npos) << r.output;
}

TEST(Cli, WrongTypeNamesTheJsonPath) {
  const std::string dir = tempDir("type");
  std::string text = eurocZupt();
  text.replace(text.find("\"duration_s\": 12"), 16, "\"duration_s\": \"twelve\"");
  const Result r = run("validate " + writeFile(dir, "d.json", text));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("/source/duration_s"), std::string::npos) << r.output;
}

TEST(Cli, MissingRequiredFieldNamesTheJsonPath) {
  const std::string dir = tempDir("missing");
  std::string text = eurocZupt();
  text.replace(text.find("\"inputs\": [\"imu\"], "), 19, "");
  const Result r = run("validate " + writeFile(dir, "d.json", text));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("/plugins/0/inputs"), std::string::npos) << r.output;
}

TEST(Cli, MissingLibraryListsTheSearchedPaths) {
  const std::string dir = tempDir("nolib");
  std::string text = eurocZupt();
  const std::string lib = kTestPlugins + "/libsuperodom_zupt.so";
  text.replace(text.find(lib), lib.size(), "no_such_sensor_plugin");
  const Result r = run("validate " + writeFile(dir, "d.json", text));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("plugin 'no_such_sensor_plugin' not found; searched:"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("lib/superodom/plugins/libsuperodom_no_such_sensor_plugin.so"),
            std::string::npos)
      << r.output;
}

// docs/deployment.md says `validate` checks that each plugin accepts its params; it only loaded
// the libraries, so params that `run` refused passed validation. Now validate creates each
// enabled plugin with its params and fails with the same message as run.
TEST(Cli, ValidateCreatesEachPluginWithItsParams) {
  const std::string dir = tempDir("validate_params");
  std::string text = eurocZupt();
  text.replace(text.find("\"params\": {}"), 12, "\"params\": {\"window_s\": -1}");
  const std::string cfg = writeFile(dir, "d.json", text);
  const Result v = run("validate " + cfg);
  EXPECT_EQ(v.status, 1) << v.output;
  const std::string expected =
      "plugin 'zupt' (zupt): create failed: params: every value must be positive";
  EXPECT_NE(v.output.find(expected), std::string::npos) << v.output;
  EXPECT_EQ(v.output.find(": valid ("), std::string::npos) << v.output;
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find(expected), std::string::npos) << r.output;
  // The same deployment with valid params validates.
  const Result ok = run("validate " + writeFile(dir, "ok.json", eurocZupt()));
  EXPECT_EQ(ok.status, 0) << ok.output;
  EXPECT_NE(ok.output.find("plugin zupt: zupt "), std::string::npos) << ok.output;
}

TEST(Cli, WrongAbiPluginNamesBothVersions) {
  const std::string dir = tempDir("abi");
  std::string text = eurocZupt();
  const std::string lib = kTestPlugins + "/libsuperodom_zupt.so";
  text.replace(text.find(lib), lib.size(), kTestPlugins + "/libsuperodom_wrong_abi.so");
  const Result r = run("validate " + writeFile(dir, "d.json", text));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("ABI major mismatch"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("99.7"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("host implements ABI 1."), std::string::npos) << r.output;
}

TEST(Cli, PluginCheckPassesAndFails) {
  Result r =
      run("plugin-check " + kTestPlugins + "/libsuperodom_zupt.so --params '{\"threshold\": 1e9}'");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("plugin-check passed"), std::string::npos) << r.output;
  r = run("plugin-check " + kTestPlugins + "/libsuperodom_bad_factor.so");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("FAIL  factors valid"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("PASS  products: none published"), std::string::npos) << r.output;
}

// ABI 1.2 products: plugin-check consumes them all and checks them.
TEST(Cli, PluginCheckChecksProducts) {
  Result r = run("plugin-check " + kTestPlugins +
                 "/libsuperodom_bad_factor.so --params '{\"bad_products\": true}'");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("FAIL  products:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("non-finite coordinate"), std::string::npos) << r.output;
  r = run("plugin-check lidar");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("PASS  products: local_map in W x"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("registered_scan in B x"), std::string::npos) << r.output;
}

TEST(Cli, RunWritesEveryOutputAndIsDeterministic) {
  const std::string cfg = simulatedWheelDeployment("replay");
  const std::string dir = fs::path(cfg).parent_path().string();
  Result a = run("run " + cfg + " --out " + dir + "/a --quiet");
  ASSERT_EQ(a.status, 0) << a.output;
  EXPECT_NE(a.output.find("factors wheel:"), std::string::npos) << a.output;
  for (const char* f :
       {"trajectory.tum", "trajectory_sd.csv", "keyframes.tum", "keyframes.csv", "report.json"})
    EXPECT_TRUE(fs::exists(dir + "/a/" + f)) << f;
  EXPECT_GT(acceptedIn(dir + "/a/report.json"), 80);
  Result b = run("run " + cfg + " --out " + dir + "/b --quiet");
  ASSERT_EQ(b.status, 0) << b.output;
  for (const char* f : {"trajectory.tum", "keyframes.tum", "keyframes.csv"}) {
    std::ifstream fa(dir + "/a/" + f), fb(dir + "/b/" + f);
    std::stringstream sa, sb;
    sa << fa.rdbuf();
    sb << fb.rdbuf();
    EXPECT_GT(sa.str().size(), 100u) << f;
    EXPECT_EQ(sa.str(), sb.str()) << f << " differs between two replays";
  }
  // No temporary file is left behind.
  for (const auto& e : fs::directory_iterator(dir + "/a"))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  // The estimate follows the simulator's ground truth (IMU + wheel, 12 s, about 13 m).
  const Result ev =
      run("eval --est " + dir + "/a/keyframes.tum --gt " + dir + "/gt.tum --align se3 --json");
  ASSERT_EQ(ev.status, 0) << ev.output;
  const size_t trans = ev.output.find("\"translation_m\"");
  ASSERT_NE(trans, std::string::npos) << ev.output;
  const size_t at = ev.output.find("\"rmse\":", trans);
  ASSERT_NE(at, std::string::npos) << ev.output;
  EXPECT_LT(std::stod(ev.output.substr(at + 7)), 0.5) << ev.output;
}

TEST(Cli, RealtimeModeRunsEachPluginOnItsOwnThread) {
  const std::string cfg = simulatedWheelDeployment("realtime");
  const std::string dir = fs::path(cfg).parent_path().string() + "/rt";
  const Result r = run("run " + cfg + " --out " + dir + " --mode realtime --rate 0 --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("realtime)"), std::string::npos) << r.output;
  std::ifstream in(dir + "/report.json");
  std::string report((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(report.find("\"mode\": \"realtime\""), std::string::npos);
  EXPECT_NE(report.find("\"plugin/wheel\""), std::string::npos);
  EXPECT_GT(acceptedIn(dir + "/report.json"), 80) << report;
  // Provenance: the library file the wheel plugin ran from, with its size and time.
  const auto j = nlohmann::json::parse(report);
  ASSERT_EQ(j.at("plugins").size(), 1u) << report;
  const auto& p = j.at("plugins").at(0);
  EXPECT_EQ(p.at("id"), "wheel");
  const fs::path lib = p.at("path").get<std::string>();
  EXPECT_TRUE(lib.is_absolute()) << lib;
  ASSERT_TRUE(fs::exists(lib)) << lib;
  EXPECT_EQ(p.at("size_bytes").get<uint64_t>(), fs::file_size(lib));
  EXPECT_EQ(p.at("modified_utc").get<std::string>().size(), 20u) << p;  // 2026-12-15T13:38:09Z
}

TEST(Cli, FailedRunLeavesNoPartialOutputAndKeepsThePreviousOne) {
  const std::string dir = tempDir("fail");
  const std::string out = dir + "/out";
  fs::create_directories(out);
  writeFile(out, "report.json", "previous");
  // A bag that is not a bag.
  const std::string bag = writeFile(dir, "corrupt.bag", "#ROSBAG V2.0\nthis is not a bag at all");
  const std::string cfg = writeFile(dir, "d.json", R"({
    "source": {"type": "rosbag", "path": ")" + bag + R"(", "topics": {"/imu": "imu"}},
    "imu": {"sensor": "imu"}})");
  const Result r = run("run " + cfg + " --out " + out + " --quiet");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  std::ifstream in(out + "/report.json");
  std::string content((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(content, "previous");
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1u);
}

}  // namespace
