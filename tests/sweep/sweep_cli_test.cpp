// `superodom sweep` as a user runs it, on tiny simulated runs (3 s, LiDAR + IMU only): the local
// backend with -j 2, failed jobs recorded without stopping the sweep, resume after SIGINT and
// after SIGKILL giving the results of an uninterrupted run, and bad input refused before
// anything runs.
#include <gtest/gtest.h>

#include "../cli/run_command.h"

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kConfigs = std::string(SUPERODOM_SOURCE_DIR) + "/configs";

// Per process: the same test may run at the same time from another build tree on this machine.
std::string tempDir(const std::string& name) {
  const fs::path d =
      fs::path(::testing::TempDir()) / ("superodom_sweep_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json tinySweep(const std::vector<std::string>& deployments, std::vector<int> seeds) {
  return {{"name", "tiny"},
          {"deployments", deployments},
          {"inputs", {{{"type", "simulate"}, {"scenario", "courtyard"}}}},
          {"seeds", seeds},
          {"duration_s", 3},
          {"sensors", {{"camera", false}, {"gnss", false}, {"wheel", false}}}};
}

std::string writeSweep(const std::string& dir, const json& doc) {
  const std::string p = dir + "/sweep.json";
  std::ofstream(p) << doc.dump(2);
  return p;
}

superodom::test::CommandResult sweep(const std::string& args) {
  return superodom::test::runCommand(kBin + " sweep " + args);
}

// results.csv as id -> column -> cell, without the columns that measure time (wall times,
// real-time factor, per-module timing) or name the machine: what must be identical between
// two runs of the same sweep.
std::map<std::string, std::map<std::string, std::string>> comparable(const std::string& csv) {
  std::istringstream in(readFile(csv));
  std::string line;
  std::getline(in, line);
  std::vector<std::string> head;
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ',');) head.push_back(c);
  std::map<std::string, std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    if (line.back() == ',') cells.push_back("");
    std::map<std::string, std::string> row;
    for (size_t i = 0; i < head.size() && i < cells.size(); ++i) {
      const std::string& h = head[i];
      if (h == "wall_time_s" || h == "simulate_s" || h == "host" || h == "real_time_factor" ||
          h == "run_wall_time_s" || h.rfind("timing_", 0) == 0)
        continue;
      row[h] = cells[i];
    }
    rows[row["id"]] = row;
  }
  return rows;
}

size_t countResults(const std::string& out) {
  size_t n = 0;
  if (!fs::exists(out + "/jobs")) return 0;
  for (const auto& e : fs::directory_iterator(out + "/jobs")) {
    n += fs::exists(e.path() / "result.json") ? 1 : 0;
  }
  return n;
}

// Starts a sweep in the background (stdout/stderr to a file), returns its pid.
pid_t startSweep(const std::string& args_file, const std::string& out, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    execl(kBin.c_str(), kBin.c_str(), "sweep", args_file.c_str(), "--out", out.c_str(), "-j", "1",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

// Interrupts a sweep with `sig` once `n` jobs have results; returns the sweep's wait status.
int interruptAfter(pid_t pid, const std::string& out, size_t n, int sig) {
  const auto t0 = std::chrono::steady_clock::now();
  while (countResults(out) < n && std::chrono::steady_clock::now() - t0 < std::chrono::minutes(3)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  // Into the next job's run, so that a child is running when the signal arrives.
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  kill(pid, sig);
  int st = 0;
  waitpid(pid, &st, 0);
  return st;
}

class SweepCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // The uninterrupted reference of the resume tests: 2 deployments x 3 seeds. ctest runs each
    // test in a process of its own, some in parallel: they share one reference per build of
    // the binary, made under a lock by the first (the others' sweep finds it complete).
    const auto stamp =
        fs::last_write_time(kBin).time_since_epoch().count() ^ std::hash<std::string>{}(kBin);
    ref_dir_ =
        (fs::path(::testing::TempDir()) / ("superodom_sweep_reference_" + std::to_string(stamp)))
            .string();
    fs::create_directories(ref_dir_);
    const int lock = open((ref_dir_ + ".lock").c_str(), O_RDWR | O_CREAT, 0644);
    ASSERT_GE(lock, 0);
    ASSERT_EQ(flock(lock, LOCK_EX), 0);
    const std::string f = writeSweep(
        ref_dir_,
        tinySweep({kConfigs + "/sim_lio.json", kConfigs + "/sim_lidar_only.json"}, {1, 2, 3}));
    const auto r = sweep(f + " --out " + ref_dir_ + "/out -j 2");
    close(lock);
    ASSERT_EQ(r.status, 0) << r.output;
    ref_ = comparable(ref_dir_ + "/out/results.csv");
  }
  static std::string ref_dir_;
  static std::map<std::string, std::map<std::string, std::string>> ref_;
};
std::string SweepCli::ref_dir_;
std::map<std::string, std::map<std::string, std::string>> SweepCli::ref_;

TEST_F(SweepCli, LocalRunWritesResultsAndRerunSkipsCompleteJobs) {
  ASSERT_EQ(ref_.size(), 6u);
  for (const auto& [id, row] : ref_) {
    EXPECT_EQ(row.at("status"), "ok") << id;
    EXPECT_FALSE(row.at("ate_trans_rmse_m").empty()) << id;
    EXPECT_FALSE(row.at("factors_lio_accepted").empty()) << id;
  }
  const std::string out = ref_dir_ + "/out";
  const json j = json::parse(readFile(out + "/results.json"));
  EXPECT_EQ(j["jobs_ok"], 6);
  const std::string md = readFile(out + "/summary.md");
  EXPECT_NE(md.find("| sim_lio | courtyard | 3/3 |"), std::string::npos) << md;
  EXPECT_TRUE(fs::exists(out + "/plots/ate_courtyard.png"));
  EXPECT_TRUE(fs::exists(out + "/plots/ate_courtyard.svg"));
  // Three bags (one per seed), shared by the two deployments.
  size_t bags = 0;
  for (const auto& e : fs::directory_iterator(out + "/bags")) {
    bags += e.path().extension() == ".bag" ? 1 : 0;
  }
  EXPECT_EQ(bags, 3u);

  // A rerun runs nothing and writes the same results.
  const auto mtime = fs::last_write_time(out + "/jobs/sim_lio.courtyard.s1/result.json");
  const auto r = sweep(ref_dir_ + "/sweep.json --out " + out + " -j 2");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("6 jobs, 6 complete, 0 to run"), std::string::npos) << r.output;
  EXPECT_EQ(fs::last_write_time(out + "/jobs/sim_lio.courtyard.s1/result.json"), mtime);
  EXPECT_EQ(comparable(out + "/results.csv"), ref_);
}

TEST_F(SweepCli, FailedJobIsRecordedAndTheSweepGoesOn) {
  const std::string dir = tempDir("failed");
  // A deployment whose plugin library does not exist fails when it runs, not when validated.
  json dep = json::parse(readFile(kConfigs + "/sim_lidar_only.json"));
  dep["plugins"][0]["library"] = "no_such_plugin";
  std::ofstream(dir + "/broken.json") << dep.dump(2);
  const std::string f =
      writeSweep(dir, tinySweep({kConfigs + "/sim_lio.json", dir + "/broken.json"}, {1, 2}));
  const auto r = sweep(f + " --out " + dir + "/out -j 2");
  EXPECT_EQ(r.status, 3) << r.output;
  EXPECT_NE(r.output.find("failed: broken.courtyard.s1: run: superodom run: error:"),
            std::string::npos)
      << r.output;
  const auto rows = comparable(dir + "/out/results.csv");
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows.at("sim_lio.courtyard.s1").at("status"), "ok");
  EXPECT_EQ(rows.at("sim_lio.courtyard.s2").at("status"), "ok");
  EXPECT_EQ(rows.at("broken.courtyard.s2").at("status"), "failed");
  EXPECT_EQ(rows.at("broken.courtyard.s2").at("step"), "run");
  EXPECT_NE(rows.at("broken.courtyard.s2").at("error").find("no_such_plugin"), std::string::npos);
  EXPECT_EQ(rows.at("broken.courtyard.s2").at("exit_status"), "1");
  // The successful jobs equal the reference's.
  EXPECT_EQ(rows.at("sim_lio.courtyard.s1").at("ate_trans_rmse_m"),
            ref_.at("sim_lio.courtyard.s1").at("ate_trans_rmse_m"));
  const std::string md = readFile(dir + "/out/summary.md");
  EXPECT_NE(md.find("| broken | courtyard | 0/2 |"), std::string::npos) << md;
}

TEST_F(SweepCli, ResumeAfterSigint) {
  const std::string dir = tempDir("sigint");
  const std::string f = writeSweep(dir, json::parse(readFile(ref_dir_ + "/sweep.json")));
  const std::string out = dir + "/out";
  const int st = interruptAfter(startSweep(f, out, dir + "/log1"), out, 2, SIGINT);
  const std::string log = readFile(dir + "/log1");
  ASSERT_TRUE(WIFEXITED(st)) << log;
  EXPECT_EQ(WEXITSTATUS(st), 130) << log;
  EXPECT_NE(log.find("interrupted;"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(out + "/results.csv"));
  // No job directory is left without its marker, no half-made bag is left.
  const size_t done = countResults(out);
  EXPECT_GE(done, 2u);
  EXPECT_LT(done, 6u);
  size_t dirs = 0;
  for (const auto& e : fs::directory_iterator(out + "/jobs")) {
    ++dirs;
    EXPECT_TRUE(fs::exists(e.path() / "result.json")) << e.path();
  }
  EXPECT_EQ(dirs, done);
  for (const auto& e : fs::directory_iterator(out + "/bags")) {
    EXPECT_EQ(e.path().string().find(".partial"), std::string::npos) << e.path();
  }
  const auto r = sweep(f + " --out " + out + " -j 2");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("6 jobs, " + std::to_string(done) + " complete, " +
                          std::to_string(6 - done) + " to run"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(comparable(out + "/results.csv"), ref_);
}

TEST_F(SweepCli, ResumeAfterSigkill) {
  const std::string dir = tempDir("sigkill");
  const std::string f = writeSweep(dir, json::parse(readFile(ref_dir_ + "/sweep.json")));
  const std::string out = dir + "/out";
  const int st = interruptAfter(startSweep(f, out, dir + "/log1"), out, 3, SIGKILL);
  ASSERT_TRUE(WIFSIGNALED(st));
  // The task that was running gets SIGTERM as its parent died and removes its partial outputs;
  // whatever it leaves, the rerun redoes every job without a valid marker.
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const size_t done = countResults(out);
  EXPECT_GE(done, 3u);
  const auto r = sweep(f + " --out " + out + " -j 2");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("6 jobs, " + std::to_string(done) + " complete"), std::string::npos)
      << r.output;
  EXPECT_EQ(comparable(out + "/results.csv"), ref_);
}

TEST_F(SweepCli, BadInputIsOneErrorAndNothingRuns) {
  const std::string dir = tempDir("bad");
  json d = tinySweep({kConfigs + "/sim_lio.json"}, {1});
  d["overrides"] = {{"/estimator/window_size", {8.5}}};
  const std::string f = writeSweep(dir, d);
  const auto r = sweep(f + " --out " + dir + "/out");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_EQ(
      r.output.rfind("superodom sweep: error: " + f + ": /overrides/~1estimator~1window_size", 0),
      0u)
      << r.output;
  EXPECT_NE(r.output.find("is a number but the deployment holds an integer"), std::string::npos);
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  EXPECT_FALSE(fs::exists(dir + "/out"));

  const auto c = sweep("--collect " + dir + "/nothing");
  EXPECT_EQ(c.status, 1);
  EXPECT_NE(c.output.find("holds no sweep"), std::string::npos) << c.output;

  // The Slurm backend without Slurm: refused before anything is written.
  d.erase("overrides");
  writeSweep(dir, d);
  const auto s2 = superodom::test::runCommand("env PATH=/nonexistent " + kBin + " sweep " + f +
                                              " --out " + dir + "/out2 --backend slurm");
  EXPECT_EQ(s2.status, 1) << s2.output;
  EXPECT_NE(s2.output.find("Slurm is not installed: 'sinfo' is not in PATH"), std::string::npos)
      << s2.output;
  EXPECT_FALSE(fs::exists(dir + "/out2"));
}

TEST_F(SweepCli, SlurmNotReachable) {
  if (superodom::test::runCommand("command -v sinfo").status != 0) {
    GTEST_SKIP() << "Slurm client not installed (scripts/install_deps.sh installs it)";
  }
  const std::string dir = tempDir("unreachable");
  // A cluster whose controller port nobody listens on.
  std::ofstream(dir + "/slurm.conf") << "ClusterName=nowhere\nSlurmctldHost=localhost\n"
                                        "SlurmctldPort=9\nMessageTimeout=2\nAuthType=auth/none\n"
                                        "NodeName=localhost CPUs=1 State=UNKNOWN\n"
                                        "PartitionName=debug Nodes=localhost Default=YES\n";
  const std::string f = writeSweep(dir, tinySweep({kConfigs + "/sim_lio.json"}, {1}));
  const auto r =
      superodom::test::runCommand("env SLURM_CONF=" + dir + "/slurm.conf " + kBin + " sweep " + f +
                                  " --out " + dir + "/out --backend slurm");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("superodom sweep: error: Slurm is not reachable: sinfo exited"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir + "/out"));
}

}  // namespace
