// Plugin containment against the superodom CLI: a plugin that crashes, calls exit(), hangs,
// sleeps or floods the log is named, reported and (out of process) survived. The misbehaving
// plugin is tests/host/plugins/misbehaving_plugin.c, a plain C plugin against the SDK.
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
const std::string kMisbehaving = kTestPlugins + "/libsuperodom_misbehaving.so";
const std::string kData = std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data";

Result run(const std::string& args) {
  return superodom::test::runCommand("SUPERODOM_DATA='" + kData + "' " + kBin + " " + args);
}

std::string tempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("superodom_containment_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

std::string writeFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// `duration_s` of the real EuRoC IMU with the ZUPT example plugin and the misbehaving plugin as
// instance "bad" with `params` (a JSON object) and `extra` keys (e.g. `"isolation": "process"`).
std::string deployment(const std::string& params, const std::string& extra = "",
                       double duration_s = 12) {
  std::ostringstream os;
  os << R"({
  "name": "containment",
  "source": {"type": "euroc", "path": "${SUPERODOM_DATA}/euroc_v1_01_micro_kimera",
             "topics": {"imu0": "imu"}, "duration_s": )"
     << duration_s << R"(},
  "imu": {"sensor": "imu",
          "noise": {"gyro_noise_density": 1.6968e-4, "acc_noise_density": 2.0e-3,
                    "gyro_random_walk": 1.9393e-5, "acc_random_walk": 3.0e-3}},
  "plugins": [
    {"name": "zupt", "library": ")"
     << kTestPlugins << R"(/libsuperodom_zupt.so", "inputs": ["imu"]},
    {"name": "bad", "library": ")"
     << kMisbehaving << R"(", "inputs": ["imu"], "params": )" << params
     << (extra.empty() ? "" : ", " + extra) << R"(}]
})";
  return os.str();
}

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

// --- in process: a fatal signal or exit() names the plugin ------------------------------------

struct FatalCase {
  const char* action;
  const char* where;
  const char* expect;  // in the message
};

class InProcessFatal : public ::testing::TestWithParam<FatalCase> {};

TEST_P(InProcessFatal, NamesPluginLibraryAndCall) {
  const FatalCase c = GetParam();
  const std::string dir = tempDir(std::string("fatal_") + c.action + "_" + c.where);
  const std::string cfg =
      writeFile(dir, "d.json",
                deployment(std::string(R"({"action": ")") + c.action + R"(", "in": ")" +
                           c.where + R"(", "after": 50})"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, c.expect)) << r.output;
  EXPECT_TRUE(contains(r.output, "plugin 'bad' (library " + kMisbehaving + ")")) << r.output;
  const std::string call = std::string(c.where) == "measurement" ? "on_measurement" : c.where;
  EXPECT_TRUE(contains(r.output, "in " + call)) << r.output;
  if (call == "on_measurement") {
    EXPECT_TRUE(contains(r.output, "(sensor 'imu', t=")) << r.output;
  }
  // Nothing half-written: a run that dies writes no outputs.
  EXPECT_FALSE(fs::exists(dir + "/out/report.json"));
}

INSTANTIATE_TEST_SUITE_P(
    Containment, InProcessFatal,
    ::testing::Values(FatalCase{"segv", "measurement", "fatal signal SIGSEGV"},
                      FatalCase{"abort", "measurement", "fatal signal SIGABRT"},
                      FatalCase{"fpe", "measurement", "fatal signal SIGFPE"},
                      FatalCase{"exit", "measurement", "called exit()"},
                      FatalCase{"segv", "create", "fatal signal SIGSEGV"},
                      FatalCase{"abort", "start", "fatal signal SIGABRT"},
                      FatalCase{"exit", "stop", "called exit()"}),
    [](const ::testing::TestParamInfo<FatalCase>& i) {
      return std::string(i.param.action) + "_in_" + i.param.where;
    });

TEST(Containment, InProcessExitFromPluginIsNotExitZero) {
  const std::string dir = tempDir("exit_status");
  const std::string cfg = writeFile(dir, "d.json", deployment(R"({"action": "exit"})"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  EXPECT_EQ(r.status, 1) << r.output;
}

TEST(Containment, InProcessRealTimeWorkerCrashNamesThePlugin) {
  const std::string dir = tempDir("fatal_realtime");
  const std::string cfg = writeFile(dir, "d.json", deployment(R"({"action": "segv"})"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet --mode realtime --rate 0");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "fatal signal SIGSEGV (segmentation fault) at address 0x0 in plugin 'bad'"))
      << r.output;
}

// A crash on a thread the plugin started itself (in no host call) is attributed by the
// faulting instruction's address.
TEST(Containment, InProcessCrashOnPluginThreadNamesTheLibrary) {
  const std::string dir = tempDir("fatal_thread");
  const std::string cfg =
      writeFile(dir, "d.json", deployment(R"({"action": "segv", "in": "thread"})"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "fatal signal SIGSEGV (segmentation fault) at address 0x0 in "
                                 "the code of plugin library " +
                                     kMisbehaving))
      << r.output;
}

// --- plugin-check runs the plugin in a child process -------------------------------------

struct CheckCase {
  const char* params;
  const char* expect;              // in the FAIL line
  const char* line = "containment";  // which line fails
};

class PluginCheckContains : public ::testing::TestWithParam<CheckCase> {};

// Before: plugin-check died with the plugin and printed nothing.
TEST_P(PluginCheckContains, ReportsTheFailureNamingThePlugin) {
  const CheckCase c = GetParam();
  const Result r = run("plugin-check " + kMisbehaving + " --params '" + c.params +
                       "' --duration 1 --call-timeout 2");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_TRUE(contains(r.output, "plugin-check FAILED")) << r.output;
  EXPECT_TRUE(contains(r.output, std::string("FAIL  ") + c.line + ": plugin 'misbehaving' (library " +
                                     kMisbehaving))
      << r.output;
  EXPECT_TRUE(contains(r.output, c.expect)) << r.output;
}

INSTANTIATE_TEST_SUITE_P(
    Containment, PluginCheckContains,
    ::testing::Values(
        CheckCase{R"({"action": "segv"})",
                  "killed by SIGSEGV (segmentation fault) during on_measurement (sensor 'imu', "
                  "t=1.045000000 s)"},
        CheckCase{R"({"action": "abort"})", "killed by SIGABRT (abort) during on_measurement"},
        CheckCase{R"({"action": "fpe"})",
                  "killed by SIGFPE (arithmetic exception) during on_measurement"},
        CheckCase{R"({"action": "exit"})", "exited with status 1 during on_measurement"},
        CheckCase{R"({"action": "segv", "in": "create"})", "killed by SIGSEGV (segmentation "
                                                            "fault) during create"},
        CheckCase{R"({"action": "abort", "in": "stop"})", "killed by SIGABRT (abort) during stop"},
        CheckCase{R"({"action": "hang"})",
                  "did not return from on_measurement (sensor 'imu', t=1.045000000 s) within 2 "
                  "s (call timeout): the plugin process was killed"},
        CheckCase{R"({"action": "flood", "lines": 100})", "floods the log: ", "log volume"}),
    [](const ::testing::TestParamInfo<CheckCase>& i) { return "case" + std::to_string(i.index); });

// A plugin that sleeps through every call past the time limit is stopped and failed as too
// slow rather than holding plugin-check for the whole input.
TEST(Containment, PluginCheckStopsAPluginSlowerThanItsTimeLimit) {
  const Result r = run("plugin-check " + kMisbehaving +
                       " --params '{\"action\": \"sleep\", \"sleep_ms\": 100, \"after\": 1}' "
                       "--duration 1 --time-limit 1");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_TRUE(contains(r.output, "FAIL  timing: plugin 'misbehaving' (library " + kMisbehaving))
      << r.output;
  EXPECT_TRUE(contains(r.output, "too slow: ")) << r.output;
  EXPECT_TRUE(contains(r.output, "SLOWER THAN ITS INPUT")) << r.output;
}

TEST(Containment, PluginCheckPassesAWellBehavedPluginInAChildProcess) {
  const Result r = run("plugin-check " + kMisbehaving + " --duration 1");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "in a child process")) << r.output;
  EXPECT_TRUE(contains(r.output, "PASS  containment: no crash")) << r.output;
  EXPECT_TRUE(contains(r.output, "PASS  log volume: 0 lines")) << r.output;
}

}  // namespace
