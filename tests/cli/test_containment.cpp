// Plugin containment against the superodom CLI: a plugin that crashes, calls exit(), hangs,
// sleeps or floods the log is named, reported and (out of process) survived. The misbehaving
// plugin is tests/host/plugins/misbehaving_plugin.c, a plain C plugin against the SDK. And the
// console stays quiet about expected, counted events.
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

Json readJson(const std::string& path) {
  std::ifstream in(path);
  Json j;
  in >> j;
  return j;
}

// The EuRoC deployment above with two instances of the misbehaving plugin: "good" (no fault,
// its zero-velocity factors keep the estimate going) and "bad" with `params` and `extra`.
std::string twoPlugins(const std::string& params, const std::string& extra,
                       double duration_s = 12) {
  std::string d = deployment(params, extra, duration_s);
  const std::string zupt = "{\"name\": \"zupt\", \"library\": \"" + kTestPlugins +
                           "/libsuperodom_zupt.so\", \"inputs\": [\"imu\"]}";
  const size_t at = d.find(zupt);
  d.replace(at, zupt.size(),
            "{\"name\": \"good\", \"library\": \"" + kMisbehaving +
                "\", \"inputs\": [\"imu\"], \"isolation\": \"process\"}");
  return d;
}

std::vector<Json> eventsOf(const Json& report, const std::string& module) {
  std::vector<Json> out;
  for (const auto& e : report["health_events"])
    if (e["module"] == module) out.push_back(e);
  return out;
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

// --- run with "isolation": "process" ------------------------------------------------------

// Before: the run died with the plugin (no outputs). Now the crash is a FAILED health event
// naming the signal and the call, and the other plugin's factors carry the estimate.
TEST(Containment, ProcessIsolationCrashIsAFailedEventAndTheRunCarriesOn) {
  const std::string dir = tempDir("process_crash");
  const std::string cfg = writeFile(
      dir, "d.json", twoPlugins(R"({"action": "segv", "after": 300})", R"("isolation": "process")"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "[bad] error: failed: the plugin process (pid ")) << r.output;
  const Json report = readJson(dir + "/out/report.json");
  const auto ev = eventsOf(report, "bad");
  ASSERT_EQ(ev.size(), 1u) << report["health_events"].dump(1);
  EXPECT_EQ(ev[0]["state"], "failed");
  const std::string reason = ev[0]["reason"];
  EXPECT_TRUE(contains(reason, "killed by SIGSEGV (segmentation fault) during on_measurement "
                               "(sensor 'imu', t="))
      << reason;
  EXPECT_TRUE(contains(reason, "not restarted (restart: false)")) << reason;
  EXPECT_EQ(report["plugin_calls"]["bad"]["state"], "failed");
  EXPECT_EQ(report["plugin_calls"]["bad"]["isolation"], "process");
  EXPECT_EQ(report["plugin_calls"]["bad"]["failures"], 1);
  // The calls that returned: the 300th is the one it died in.
  EXPECT_EQ(report["plugin_calls"]["bad"]["sensors"]["imu"]["calls"], 299);
  // The survivor's factors over the whole input: 12 s at one per 0.1 s, minus those before
  // initialisation.
  EXPECT_EQ(report["plugin_calls"]["good"]["state"], "ok");
  EXPECT_GT(report["factors"]["good"]["accepted"].get<int>(), 90) << report["factors"].dump();
  EXPECT_GT(report["keyframes"].get<int>(), 90);
}

// The same in real time, paced (the core thread steps behind the IMU, each plugin's calls on its
// worker thread): the crash is contained on the worker and the run carries on.
TEST(Containment, ProcessIsolationCrashInRealTimeIsAFailedEventAndTheRunCarriesOn) {
  const std::string dir = tempDir("process_crash_realtime");
  const std::string cfg =
      writeFile(dir, "d.json",
                twoPlugins(R"({"action": "segv", "after": 300})", R"("isolation": "process")", 6));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet --mode realtime --rate 1");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "[bad] error: failed: the plugin process (pid ")) << r.output;
  const Json report = readJson(dir + "/out/report.json");
  const auto ev = eventsOf(report, "bad");
  ASSERT_GE(ev.size(), 1u) << report["health_events"].dump(1);
  EXPECT_EQ(ev[0]["state"], "failed");
  EXPECT_TRUE(contains(ev[0]["reason"], "killed by SIGSEGV (segmentation fault) during "
                                        "on_measurement (sensor 'imu', t="))
      << ev[0].dump();
  EXPECT_EQ(report["plugin_calls"]["bad"]["state"], "failed");
  EXPECT_EQ(report["plugin_calls"]["bad"]["failures"], 1);
  // The plugin counts what reached it: the 300th measurement it got is the one it died in,
  // whatever its worker skipped before (core.skipped_behind).
  EXPECT_EQ(report["plugin_calls"]["bad"]["sensors"]["imu"]["calls"], 299);
  EXPECT_EQ(report["plugin_calls"]["good"]["state"], "ok");
  EXPECT_GT(report["factors"]["good"]["accepted"].get<int>(), 0) << report["factors"].dump();
  EXPECT_GT(report["core"]["steps"].get<int>(), 1000) << report["core"].dump();
  EXPECT_GT(report["keyframes"].get<int>(), 0);
}

// restart: true restarts the child after 1, 2, 4 ... s of input, max_restarts times.
TEST(Containment, ProcessIsolationRestartsWithBackOffUpToTheLimit) {
  const std::string dir = tempDir("process_restart");
  const std::string cfg = writeFile(
      dir, "d.json",
      twoPlugins(R"({"action": "abort", "after": 50})",
                 R"("isolation": "process", "restart": true, "max_restarts": 2)"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  const Json report = readJson(dir + "/out/report.json");
  const auto ev = eventsOf(report, "bad");
  ASSERT_EQ(ev.size(), 5u) << report["health_events"].dump(1);
  const char* states[] = {"failed", "ok", "failed", "ok", "failed"};
  for (size_t k = 0; k < 5; ++k) EXPECT_EQ(ev[k]["state"], states[k]) << ev[k].dump();
  EXPECT_TRUE(contains(ev[0]["reason"], "restart 1 of 2 after 1 s of input")) << ev[0].dump();
  EXPECT_TRUE(contains(ev[1]["reason"], "plugin process restarted (restart 1 of 2)"));
  EXPECT_TRUE(contains(ev[2]["reason"], "restart 2 of 2 after 2 s of input")) << ev[2].dump();
  EXPECT_TRUE(contains(ev[4]["reason"], "no restart left (max_restarts 2)")) << ev[4].dump();
  // Each child crashes at its 50th IMU sample (0.25 s at 200 Hz); the restarts come after 1 s
  // and 2 s of input time, so their times are fixed by the input, not by the wall clock.
  const double t0 = ev[0]["t"];
  EXPECT_NEAR(ev[1]["t"].get<double>() - t0, 1.0, 0.01);
  EXPECT_NEAR(ev[2]["t"].get<double>() - t0, 1.0 + 0.245, 0.01);
  EXPECT_NEAR(ev[3]["t"].get<double>() - ev[2]["t"].get<double>(), 2.0, 0.01);
  EXPECT_EQ(report["plugin_calls"]["bad"]["restarts"], 2);
  EXPECT_EQ(report["plugin_calls"]["bad"]["failures"], 3);
}

// A call that does not return within call_timeout_s: the child is killed, the run goes on.
TEST(Containment, ProcessIsolationHangIsKilledAfterTheCallTimeout) {
  const std::string dir = tempDir("process_hang");
  const std::string cfg = writeFile(
      dir, "d.json",
      twoPlugins(R"({"action": "hang", "after": 100})",
                 R"("isolation": "process", "call_timeout_s": 1)", 4));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  const Json report = readJson(dir + "/out/report.json");
  const auto ev = eventsOf(report, "bad");
  ASSERT_EQ(ev.size(), 1u) << report["health_events"].dump(1);
  EXPECT_EQ(ev[0]["state"], "failed");
  EXPECT_TRUE(contains(ev[0]["reason"], "did not return from on_measurement (sensor 'imu', t="))
      << ev[0].dump();
  EXPECT_TRUE(contains(ev[0]["reason"], "within 1 s (call timeout): the plugin process was killed"))
      << ev[0].dump();
}

TEST(Containment, ProcessIsolationExitAndCreateCrash) {
  {
    const std::string dir = tempDir("process_exit");
    const std::string cfg = writeFile(
        dir, "d.json", twoPlugins(R"({"action": "exit"})", R"("isolation": "process")", 4));
    const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
    ASSERT_EQ(r.status, 0) << r.output;
    const auto ev = eventsOf(readJson(dir + "/out/report.json"), "bad");
    ASSERT_EQ(ev.size(), 1u);
    EXPECT_TRUE(contains(ev[0]["reason"], "exited with status 1 during on_measurement"))
        << ev[0].dump();
  }
  {
    // A crash in create is the deployment failing to start, as a create error is in process:
    // one line naming the plugin, no outputs.
    const std::string dir = tempDir("process_create");
    const std::string cfg =
        writeFile(dir, "d.json",
                  twoPlugins(R"({"action": "segv", "in": "create"})", R"("isolation": "process")"));
    const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_TRUE(contains(r.output, "superodom run: error: plugin 'bad' (library " + kMisbehaving +
                                       "): the plugin process (pid "))
        << r.output;
    EXPECT_TRUE(contains(r.output, "killed by SIGSEGV (segmentation fault) during create"))
        << r.output;
    EXPECT_FALSE(fs::exists(dir + "/out/report.json"));
  }
}

TEST(Containment, RestartNeedsProcessIsolation) {
  const std::string dir = tempDir("restart_in_process");
  const std::string cfg =
      writeFile(dir, "d.json", deployment(R"({})", R"("restart": true)"));
  const Result r = run("validate " + cfg);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_TRUE(contains(r.output, "/plugins/1/restart")) << r.output;
  EXPECT_TRUE(contains(r.output, "restart needs \"isolation\": \"process\"")) << r.output;
}

// Replay with the LiDAR plugin out of process gives the in-process files byte for byte: every
// call waits for its reply, and the plugin's service calls reach the host in the same order.
TEST(Containment, ProcessIsolationReplayIsByteIdenticalOnSimLio) {
  const std::string dir = tempDir("process_bytes");
  const Result sim = run("simulate --scenario courtyard --duration 4 --seed 3 --no-camera "
                         "--no-wheel --no-gnss --out " +
                         dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
  Json d = readJson(std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_lio.json");
  d["plugins"][0]["isolation"] = "process";
  const std::string cfg = writeFile(dir, "sim_lio_process.json", d.dump(1));
  const Result a = run("run configs/sim_lio.json --input " + dir + "/sim.bag --out " + dir +
                       "/in --quiet");
  const Result b = run("run " + cfg + " --input " + dir + "/sim.bag --out " + dir + "/out --quiet");
  ASSERT_EQ(a.status, 0) << a.output;
  ASSERT_EQ(b.status, 0) << b.output;
  for (const char* f : {"trajectory.tum", "trajectory_sd.csv", "keyframes.tum", "keyframes.csv"}) {
    std::ifstream fa(dir + "/in/" + f, std::ios::binary), fb(dir + "/out/" + f, std::ios::binary);
    const std::string ca((std::istreambuf_iterator<char>(fa)), std::istreambuf_iterator<char>());
    const std::string cb((std::istreambuf_iterator<char>(fb)), std::istreambuf_iterator<char>());
    EXPECT_FALSE(ca.empty()) << f;
    EXPECT_TRUE(ca == cb) << f << " differs between in-process and process isolation";
  }
  const Json report = readJson(dir + "/out/report.json");
  EXPECT_EQ(report["plugin_calls"]["lio"]["isolation"], "process");
  EXPECT_GE(report["keyframes"].get<int>(), 25);
}

// --- a plugin slower than its budget is reported DEGRADED ----------------------------------

// Before: a plugin sleeping through its calls was never reported. The automatic budget is twice
// the input period (EuRoC IMU: 5 ms, so 10 ms); the last 30 calls sleep 40 ms each.
TEST(Containment, PluginSlowerThanItsBudgetIsDegraded) {
  const std::string dir = tempDir("slow");
  const std::string cfg = writeFile(
      dir, "d.json", deployment(R"({"action": "sleep", "sleep_ms": 40, "after": 770})", "", 4));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "[bad] warning: slower than its budget: median ")) << r.output;
  const Json report = readJson(dir + "/out/report.json");
  const auto ev = eventsOf(report, "bad");
  ASSERT_EQ(ev.size(), 1u) << report["health_events"].dump(1);
  EXPECT_EQ(ev[0]["state"], "degraded");
  EXPECT_TRUE(contains(ev[0]["reason"], "per 'imu' measurement over the last 20 > 10.0 ms (twice "
                                        "the input period of 5.0 ms; deployment key budget_ms)"))
      << ev[0].dump();
  const Json& imu = report["plugin_calls"]["bad"]["sensors"]["imu"];
  EXPECT_GE(imu["over_budget"].get<int>(), 30) << imu.dump();
  EXPECT_EQ(imu["slow_events"], 1);
  EXPECT_NEAR(imu["budget_ms"].get<double>(), 10.0, 0.01);
  EXPECT_GE(imu["max_ms"].get<double>(), 40.0);
  // The fast plugin next to it is not reported.
  EXPECT_TRUE(eventsOf(report, "zupt").empty());
  EXPECT_EQ(report["plugin_calls"]["zupt"]["sensors"]["imu"]["slow_events"], 0);
}

// A configured budget replaces the automatic one; a single call far over it is reported at
// once (a plugin sleeping 1.5 s per measurement is not left for a window of 20 calls).
TEST(Containment, ConfiguredBudgetAndASingleVerySlowCall) {
  {
    const std::string dir = tempDir("budget_ok");
    const std::string cfg = writeFile(
        dir, "d.json",
        deployment(R"({"action": "sleep", "sleep_ms": 40, "after": 770})", R"("budget_ms": 200)",
                   4));
    const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
    ASSERT_EQ(r.status, 0) << r.output;
    const Json report = readJson(dir + "/out/report.json");
    EXPECT_TRUE(eventsOf(report, "bad").empty()) << report["health_events"].dump(1);
    EXPECT_EQ(report["plugin_calls"]["bad"]["sensors"]["imu"]["budget_ms"], 200.0);
  }
  {
    const std::string dir = tempDir("budget_single");
    const std::string cfg = writeFile(
        dir, "d.json", deployment(R"({"action": "sleep", "sleep_ms": 1500, "after": 799})", "", 4));
    const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
    ASSERT_EQ(r.status, 0) << r.output;
    const auto ev = eventsOf(readJson(dir + "/out/report.json"), "bad");
    ASSERT_GE(ev.size(), 1u);
    EXPECT_EQ(ev[0]["state"], "degraded");
    EXPECT_TRUE(contains(ev[0]["reason"], "slower than its budget: one 'imu' measurement took "))
        << ev[0].dump();
  }
}

// --- log floods -----------------------------------------------------------------------------

// 400 warnings per measurement, every one a different text: the console gets a rate-limited
// trickle and one summary line, and the host keeps no per-message state beyond 64 kinds.
TEST(Containment, LogFloodOfDistinctLinesIsRateLimitedAndSummarised) {
  const std::string dir = tempDir("flood");
  const std::string cfg = writeFile(
      dir, "d.json", deployment(R"({"action": "flood", "lines": 400, "distinct": 2, "after": 1})",
                                "", 4));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  size_t lines = 0;
  for (char c : r.output) lines += c == '\n';
  // 320 000 warnings; printed: at most 20 per second of wall time plus the summary.
  EXPECT_LT(lines, 400u) << r.output.substr(0, 2000);
  EXPECT_TRUE(contains(r.output, "lines of more than 64 different messages, not summarised"))
      << r.output.substr(r.output.size() > 2000 ? r.output.size() - 2000 : 0);
}

// --- a quiet console (expected events summarised, not warned) -----------------------------

// Factors submitted before the core's initialisation are rejected as expected and counted.
// Before: one warning per factor from the wheel plugin (19 in the Husky demo's first second;
// later folded into the first and an "N more like" line). Now no warning at all, and the run's
// summary gives each plugin's rejections by reason.
TEST(QuietConsole, ExpectedRejectionsAreCountedInTheSummaryNotWarned) {
  const std::string dir = tempDir("quiet");
  const Result sim = run("simulate --scenario courtyard --duration 6 --seed 2 --no-gnss "
                         "--no-camera --out " +
                         dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
  for (const char* config : {"sim_wheel", "sim_lio"}) {
    const Result r = run(std::string("run configs/") + config + ".json --input " + dir +
                         "/sim.bag --out " + dir + "/out_" + config + " --quiet");
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_FALSE(contains(r.output, "warning")) << r.output;
    const Json report = readJson(dir + "/out_" + config + "/report.json");
    const std::string plugin = std::string(config) == "sim_wheel" ? "wheel" : "lio";
    const int before_init = report["factors"][plugin]["rejected_by_reason"]["before_init"];
    EXPECT_GT(before_init, 0) << report["factors"].dump();
    EXPECT_TRUE(contains(r.output, "  factors " + plugin + ": ")) << r.output;
    EXPECT_TRUE(contains(r.output, "before_init " + std::to_string(before_init))) << r.output;
  }
}

}  // namespace
