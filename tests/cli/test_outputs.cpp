// The output set of `superodom run` (docs/outputs.md) against real interruptions: SIGINT and
// SIGTERM sent by the test to a running child (graceful stop), a second signal (immediate
// abort), SIGKILL, and a file size limit (ulimit -f) that makes a write fail. Whatever happens,
// the directory holds one whole set, the previous one or the new one, and no temporary file.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>

#include "report_checks.h"
#include "run_command.h"

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kConfigs = std::string(SUPERODOM_SOURCE_DIR) + "/configs";

superodom::test::CommandResult sh(const std::string& command) {
  return superodom::test::runCommand(command);
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Every entry of `dir`: a file's content, or "<dir>" for a directory.
std::map<std::string, std::string> listing(const fs::path& dir) {
  std::map<std::string, std::string> m;
  for (const auto& e : fs::directory_iterator(dir))
    m[e.path().filename().string()] = e.is_directory() ? "<dir>" : slurp(e.path());
  return m;
}

size_t hiddenEntries(const fs::path& dir) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().filename().string()[0] == '.';
  return n;
}

// A child `superodom ...` whose output goes to `log`; the pid is superodom's own (sh execs it).
class Child {
 public:
  Child(const std::string& command, const fs::path& log) {
    pid_ = fork();
    if (pid_ == 0) {
      const std::string c = "exec " + command + " >'" + log.string() + "' 2>&1";
      execl("/bin/sh", "sh", "-c", c.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
  }
  ~Child() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  void signal(int sig) const { ::kill(pid_, sig); }
  // Exit code, or -signal when a signal ended it, or -1000 after timeout_s.
  int wait(double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      int st = 0;
      if (waitpid(pid_, &st, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(st) ? WEXITSTATUS(st) : -WTERMSIG(st);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1000;
  }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
};

bool waitFor(const std::function<bool()>& ok, double timeout_s) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < end) {
    if (ok()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return ok();
}

// Until the run writes into `out` (its partial directory exists), then `more_s` seconds more.
void waitUntilRunning(const fs::path& out, double more_s) {
  EXPECT_TRUE(waitFor(
      [&] {
        std::error_code ec;
        for (const auto& e : fs::directory_iterator(out, ec))
          if (e.path().filename().string().rfind(".superodom-partial-", 0) == 0) return true;
        return false;
      },
      60));
  std::this_thread::sleep_for(std::chrono::duration<double>(more_s));
}

// First and last row time [s] of a TUM file.
std::pair<double, double> span(const fs::path& tum) {
  std::ifstream in(tum);
  double first = 0, last = 0;
  bool any = false;
  for (std::string l; std::getline(in, l);) {
    if (l.empty() || l[0] == '#') continue;
    const double t = std::stod(l);
    if (!any) first = t;
    any = true;
    last = t;
  }
  return {first, last};
}

class OutputsCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::path(::testing::TempDir()) /
            ("superodom_outputs_" + std::to_string(static_cast<long>(getpid())));
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  // Simulated IMU + wheel drives, made on first use: "short" (6 s) and "other" (6 s, another
  // seed) for the previous outputs, "long" (40 s) to interrupt.
  static std::string bag(const std::string& name) {
    const fs::path path = root_ / (name + ".bag");
    if (fs::exists(path)) return path.string();
    const int seconds = name == "long" ? 40 : 6;
    const int seed = name == "other" ? 5 : 4;
    const auto r =
        sh(kBin + " simulate --scenario courtyard --duration " + std::to_string(seconds) +
           " --seed " + std::to_string(seed) + " --no-camera --no-lidar --no-gnss --out " +
           path.string() + " --gt " + (root_ / (name + "_gt.tum")).string() + " 2>&1");
    EXPECT_EQ(r.status, 0) << r.output;
    return path.string();
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    if (!::testing::Test::HasFailure()) fs::remove_all(root_, ec);
  }
  void SetUp() override {
    dir_ = root_ / ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  std::string run(const std::string& bag, const fs::path& out, const std::string& args = "",
                  const std::string& config = "sim_wheel.json") const {
    return kBin + " run " + kConfigs + "/" + config + " --input " + OutputsCli::bag(bag) +
           " --out " + out.string() + " --quiet " + args;
  }
  // The previous run's complete outputs in `out`, as they are.
  std::map<std::string, std::string> previous(const fs::path& out) const {
    const auto r = sh(run("short", out) + " 2>&1");
    EXPECT_EQ(r.status, 0) << r.output;
    EXPECT_TRUE(fs::exists(out / "report.json"));
    return listing(out);
  }
  // The report of an interrupted run into `out`, checked: complete set, counts add up.
  Json interruptedReport(const fs::path& out, const std::string& signal_name) const {
    EXPECT_EQ(hiddenEntries(out), 0u);
    for (const auto& e : fs::directory_iterator(out))
      EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
    for (const char* f : {"trajectory.tum", "trajectory_sd.csv", "keyframes.tum", "keyframes.csv"})
      EXPECT_TRUE(fs::exists(out / f)) << f;
    const Json report = superodom::test::readReport((out / "report.json").string());
    EXPECT_EQ(report["interrupted"], true);
    EXPECT_EQ(report["interrupted_by"], signal_name);
    EXPECT_EQ(superodom::test::expectStreamCountsAddUp(report), 2);
    EXPECT_EQ(superodom::test::expectFactorCountsAddUp(report), 1);
    // The input stopped part-way; the trajectory reaches the input time reported.
    const auto [t0, t1] = span(out / "trajectory.tum");
    const double reached = report["input_time_reached_s"].get<double>();
    EXPECT_GT(reached - t0, 0.5) << report.dump().substr(0, 400);
    EXPECT_LT(reached - t0, 30.0);
    EXPECT_NEAR(t1, reached, 0.05);
    EXPECT_GT(report["keyframes"].get<int>(), 0);
    return report;
  }

  static fs::path root_;
  fs::path dir_;
};
fs::path OutputsCli::root_;

// SIGINT to a real-time run at --rate 1: the input stops, the window is flushed, the whole set
// is written and says so; exit status 130 (before: killed by the signal, temporaries left).
TEST_F(OutputsCli, SigintStopsARealTimeRunAndWritesACompleteSet) {
  const fs::path out = dir_ / "out";
  Child c(run("long", out, "--mode realtime --rate 1"), dir_ / "run.log");
  waitUntilRunning(out, 2.0);
  c.signal(SIGINT);
  const int rc = c.wait(60);
  const std::string log = slurp(dir_ / "run.log");
  ASSERT_EQ(rc, 130) << log;
  EXPECT_NE(log.find("SIGINT: input stopped at t = "), std::string::npos) << log;
  const Json report = interruptedReport(out, "SIGINT");
  EXPECT_EQ(report["mode"], "realtime");
  EXPECT_LT(report["input_duration_s"].get<double>(), 30.0);
}

// SIGTERM to a replay run: the same graceful stop, exit status 143. The 40 s drive takes
// about 3 s of CPU to replay; the signal comes 0.3 s after the run starts writing.
TEST_F(OutputsCli, SigtermStopsAReplayRunAndWritesACompleteSet) {
  const fs::path out = dir_ / "out";
  Child c(run("long", out, "--mode replay"), dir_ / "run.log");
  waitUntilRunning(out, 0.3);
  c.signal(SIGTERM);
  const int rc = c.wait(60);
  const std::string log = slurp(dir_ / "run.log");
  ASSERT_EQ(rc, 143) << log;
  EXPECT_NE(log.find("SIGTERM: input stopped at t = "), std::string::npos) << log;
  const Json report = interruptedReport(out, "SIGTERM");
  EXPECT_EQ(report["mode"], "replay");
}

// A second signal while the first one's flush runs: the process ends at once, the previous
// outputs stay as they were, and the unpublished files go with it. (SIGINT then SIGTERM: two
// different signals are never merged into one by the kernel, as two SIGINTs sent back to back
// can be.)
TEST_F(OutputsCli, ASecondSignalAbortsAtOnceAndLeavesThePreviousOutputs) {
  const fs::path out = dir_ / "out";
  const auto before = previous(out);
  Child c(run("long", out, "--mode realtime --rate 1"), dir_ / "run.log");
  waitUntilRunning(out, 1.0);
  c.signal(SIGINT);
  c.signal(SIGTERM);
  const int rc = c.wait(60);
  ASSERT_TRUE(rc == -SIGTERM || rc == -SIGINT) << rc << "\n" << slurp(dir_ / "run.log");
  EXPECT_EQ(listing(out), before);
}

// SIGKILL mid-run: the previous outputs are untouched; the dead run's partial directory is all
// it leaves, and the next run into the directory removes it with a log line (before: the
// trajectory's "*.tmp.<pid>" files stayed for good).
TEST_F(OutputsCli, SigkillLeavesThePreviousOutputsAndTheNextRunCleansUp) {
  const fs::path out = dir_ / "out";
  const auto before = previous(out);
  Child c(run("long", out, "--mode realtime --rate 1"), dir_ / "run.log");
  waitUntilRunning(out, 1.5);
  const pid_t pid = c.pid();
  c.signal(SIGKILL);
  ASSERT_EQ(c.wait(30), -SIGKILL);
  auto now = listing(out);
  const std::string partial = ".superodom-partial-" + std::to_string(pid);
  ASSERT_EQ(now.count(partial), 1u) << "left: " << now.size();
  now.erase(partial);
  EXPECT_EQ(now, before);
  const auto next = sh(run("short", out) + " 2>&1");
  ASSERT_EQ(next.status, 0) << next.output;
  EXPECT_NE(next.output.find("removed " + partial), std::string::npos) << next.output;
  EXPECT_EQ(hiddenEntries(out), 0u);
  // The same input again: the same files (report.json's timing aside).
  auto after = listing(out);
  auto same = before;
  ASSERT_EQ(after.count("report.json"), 1u);
  after.erase("report.json");
  same.erase("report.json");
  EXPECT_EQ(after, same);
}

// A write that fails (a file size limit; a full disk behaves the same) leaves the previous
// outputs, with one error naming the file. Without the IMU-rate trajectory the largest file is
// keyframes.csv, written after keyframes.tum: before, the new keyframes.tum was already in place
// next to the previous run's keyframes.csv and report.json.
TEST_F(OutputsCli, AWriteFailureLeavesThePreviousOutputs) {
  for (const bool imu_rate : {true, false}) {
    SCOPED_TRACE(imu_rate ? "imu-rate trajectory" : "keyframes only");
    const std::string tag = imu_rate ? "with_traj" : "kf_only";
    Json cfg = Json::parse(slurp(kConfigs + "/sim_wheel.json"));
    cfg["output"]["imu_rate_trajectory"] = imu_rate;
    const fs::path cfg_file = dir_ / (tag + ".json");
    std::ofstream(cfg_file) << cfg.dump(2);
    const auto cmd = [&](const std::string& bag, const fs::path& out) {
      return kBin + " run " + cfg_file.string() + " --out " + out.string() + " --quiet --input " +
             OutputsCli::bag(bag) + " 2>&1";
    };
    // What the short drive writes: keyframes.tum fits the 32 KiB limit below, keyframes.csv
    // (and the IMU-rate trajectory) do not.
    const fs::path probe = dir_ / (tag + "_probe");
    ASSERT_EQ(sh(cmd("short", probe)).status, 0);
    ASSERT_LT(fs::file_size(probe / "keyframes.tum"), 28u * 1024);
    ASSERT_GT(fs::file_size(probe / "keyframes.csv"), 36u * 1024);
    // The previous outputs: another drive's; then the short one under the limit.
    const fs::path out = dir_ / tag;
    ASSERT_EQ(sh(cmd("other", out)).status, 0);
    const auto before = listing(out);
    const auto r = sh("ulimit -f 32; " + cmd("short", out));
    EXPECT_NE(r.status, 0) << r.output;
    EXPECT_NE(r.output.find("File too large"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(imu_rate ? "trajectory" : "keyframes.csv"), std::string::npos)
        << r.output;
    EXPECT_EQ(listing(out), before);
  }
}

// A file of an earlier run that the new set does not have (here a GNSS run's ENU trajectory
// and a map) goes when the new set is published: it must not pass for part of it. Other files
// stay.
TEST_F(OutputsCli, FilesOfAnEarlierSetThatTheNewOneLacksAreRemoved) {
  const fs::path out = dir_ / "out";
  fs::create_directories(out);
  std::ofstream(out / "trajectory_enu.tum") << "1 2 3 4 0 0 0 1\n";
  std::ofstream(out / "map.pcd") << "# .PCD v0.7\n";
  std::ofstream(out / "notes.txt") << "mine\n";
  const auto r = sh(run("short", out) + " 2>&1");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_FALSE(fs::exists(out / "trajectory_enu.tum"));
  EXPECT_FALSE(fs::exists(out / "map.pcd"));
  EXPECT_TRUE(fs::exists(out / "notes.txt"));
  const Json report = superodom::test::readReport((out / "report.json").string());
  EXPECT_EQ(report["interrupted"], false);
  EXPECT_EQ(superodom::test::expectStreamCountsAddUp(report), 2);
}

// Readers refuse a set whose publication was interrupted (the marker is still there).
TEST_F(OutputsCli, EvalRefusesAnIncompleteSet) {
  const fs::path out = dir_ / "out";
  previous(out);
  std::ofstream(out / ".superodom-committing")
      << "superodom output set 1\npartial .superodom-partial-999999\npid 999999\nlast "
         "report.json\n";
  const auto r = sh(kBin + " eval --est " + (out / "trajectory.tum").string() + " --gt " +
                    (fs::path(bag("short")).parent_path() / "short_gt.tum").string() + " 2>&1");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("is incomplete"), std::string::npos) << r.output;
  // The next run completes that publication (nothing left to move) and goes on.
  const auto next = sh(run("short", out) + " 2>&1");
  ASSERT_EQ(next.status, 0) << next.output;
  EXPECT_NE(next.output.find("finished publishing"), std::string::npos) << next.output;
  EXPECT_EQ(hiddenEntries(out), 0u);
}

// Any other command ended by a signal removes its temporary files: `superodom simulate` writes
// its bag as <bag>.tmp.<pid> and renames it when done. SIGINT, SIGTERM and SIGHUP end it with the
// previous bag and ground truth as they were and nothing else left (before: the temporary
// stayed); a SIGHUP that the parent ignores (nohup) stays ignored.
TEST_F(OutputsCli, SimulateEndedBySignalLeavesThePreviousBagAndNoTemporaryFile) {
  const fs::path bag = dir_ / "sim.bag", gt = dir_ / "gt.tum";
  const std::string args = " --scenario courtyard --seed 1 --out " + bag.string() + " --gt " +
                           gt.string();
  const auto r = sh(kBin + " simulate --duration 2" + args + " 2>&1");
  ASSERT_EQ(r.status, 0) << r.output;
  const auto before = listing(dir_);
  ASSERT_EQ(before.size(), 2u);
  for (const int sig : {SIGINT, SIGTERM, SIGHUP, 0}) {
    // 0: SIGHUP ignored by the parent, then SIGINT.
    SCOPED_TRACE(sig == 0 ? "nohup" : strsignal(sig));
    const fs::path log = root_ / ("simulate_signal_" + std::to_string(sig) + ".log");
    Child c(std::string(sig == 0 ? "nohup " : "") + kBin + " simulate --duration 600" + args, log);
    const fs::path temp = bag.string() + ".tmp." + std::to_string(c.pid());
    ASSERT_TRUE(waitFor([&] { return fs::exists(temp) && fs::file_size(temp) > 0; }, 60))
        << slurp(log);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    if (sig == 0) {
      c.signal(SIGHUP);
      EXPECT_EQ(c.wait(1.0), -1000) << "SIGHUP ignored: still running";
      c.signal(SIGINT);
      EXPECT_EQ(c.wait(60), -SIGINT) << slurp(log);
    } else {
      c.signal(sig);
      EXPECT_EQ(c.wait(60), -sig) << slurp(log);
    }
    EXPECT_EQ(listing(dir_), before);
  }
}

// The same for ROS 2 bags: an MCAP file and a bag directory (built as <dir>.tmp.<pid>/, whose
// files the handler removes with it).
TEST_F(OutputsCli, SimulateOfARos2BagEndedBySigtermLeavesThePreviousBagAndNoTemporary) {
  for (const std::string form : {"sim.mcap", "simdir --format mcap"}) {
    SCOPED_TRACE(form);
    const fs::path d = dir_ / (form == "sim.mcap" ? "file" : "dir");
    fs::create_directories(d);
    const std::string args = " --scenario courtyard --seed 1 --no-camera --out " +
                             (d / form).string() + " --gt " + (d / "gt.tum").string();
    const auto r = sh(kBin + " simulate --duration 2" + args + " 2>&1");
    ASSERT_EQ(r.status, 0) << r.output;
    const auto before = listing(d);
    const std::string bag_name = form.substr(0, form.find(' '));
    const auto bag_dir_before = form == "sim.mcap" ? before : listing(d / bag_name);
    const fs::path log = root_ / ("simulate_ros2_" + bag_name + ".log");
    Child c(kBin + " simulate --duration 600" + args, log);
    const fs::path temp = d / (bag_name + ".tmp." + std::to_string(c.pid()));
    ASSERT_TRUE(waitFor([&] { return fs::exists(temp); }, 60)) << slurp(log);
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    c.signal(SIGTERM);
    EXPECT_EQ(c.wait(60), -SIGTERM) << slurp(log);
    EXPECT_EQ(listing(d), before);
    if (form != "sim.mcap") {
      EXPECT_EQ(listing(d / bag_name), bag_dir_before);
    }
  }
}

// SIGKILL runs no handler: the temporary stays, but never under the bag's name (the previous
// bag is intact), and the next `simulate` of that bag removes it.
TEST_F(OutputsCli, SimulateKilledLeavesThePreviousBagAndTheNextSimulateRemovesItsTemporary) {
  const fs::path bag = dir_ / "sim.bag", gt = dir_ / "gt.tum";
  const std::string args = " --scenario courtyard --seed 1 --out " + bag.string() + " --gt " +
                           gt.string();
  auto r = sh(kBin + " simulate --duration 2" + args + " 2>&1");
  ASSERT_EQ(r.status, 0) << r.output;
  const auto before = listing(dir_);
  Child c(kBin + " simulate --duration 600" + args, dir_.string() + ".log");
  const fs::path temp = bag.string() + ".tmp." + std::to_string(c.pid());
  ASSERT_TRUE(waitFor([&] { return fs::exists(temp) && fs::file_size(temp) > 0; }, 60));
  c.signal(SIGKILL);
  ASSERT_EQ(c.wait(30), -SIGKILL);
  auto now = listing(dir_);
  ASSERT_EQ(now.count(temp.filename().string()), 1u);
  now.erase(temp.filename().string());
  EXPECT_EQ(now, before);
  r = sh(kBin + " simulate --duration 2" + args + " 2>&1");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(listing(dir_), before);  // the same seed and duration: the same bytes
}

}  // namespace
