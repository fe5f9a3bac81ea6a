#include "core/sweep/plan.h"

#include "core/io/atomic_file.h"
#include "core/io/output_set.h"
#include "core/sweep/process.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace superodom::sweep {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kPlanFormat = 1;

std::string readText(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json readJsonOrNull(const std::string& path) {
  std::ifstream in(path);
  if (!in) return nullptr;
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return json::parse(ss.str());
  } catch (const json::exception&) {
    return nullptr;
  }
}

// The last non-empty line a step printed on stderr: superodom's one-line error.
std::string lastLine(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  }
  if (last.size() > 500) last = last.substr(0, 500) + "...";
  return last;
}

double seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// An exclusive lock on a file beside a bag, held while the bag is made or deleted, so that the
// jobs sharing it (local workers or Slurm tasks on a shared directory) simulate it once.
class FileLock {
 public:
  explicit FileLock(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT, 0644);
    if (fd_ < 0) throw std::runtime_error("cannot open lock file '" + path + "'");
    while (::flock(fd_, LOCK_EX) != 0) {
      if (errno != EINTR || g_stop_signal) {
        ::close(fd_);
        fd_ = -1;
        throw std::runtime_error("interrupted while waiting for '" + path + "'");
      }
    }
  }
  ~FileLock() {
    if (fd_ >= 0) ::close(fd_);  // closing releases the lock
  }
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

 private:
  int fd_ = -1;
};

std::string bagMarkerPath(const json& job) {
  return job.at("input_path").get<std::string>() + ".json";
}

bool bagValid(const json& job) {
  const std::string bag = job.at("input_path");
  if (!fs::is_regular_file(bag) || !fs::is_regular_file(job.at("ground_truth").get<std::string>()))
    return false;
  const json marker = readJsonOrNull(bagMarkerPath(job));
  return marker.is_object() && marker.value("simulate", json()) == job.at("simulate");
}

void putMetric(json& m, const std::string& name, const json& v) {
  if (v.is_number()) m[name] = v.get<double>();
}

std::string columnName(std::string s) {
  for (auto& c : s) {
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9'))) c = '_';
  }
  return s;
}

const json& at(const json& j, std::initializer_list<const char*> keys) {
  static const json null_value;
  const json* cur = &j;
  for (const char* k : keys) {
    if (!cur->is_object() || !cur->contains(k)) return null_value;
    cur = &(*cur)[k];
  }
  return *cur;
}

// The metric columns of one job (docs/sweep.md, "Metrics").
json extractMetrics(const std::vector<std::string>& groups, const json& eval, const json& report) {
  json m = json::object();
  for (const auto& g : groups) {
    if (g == "ate") {
      putMetric(m, "ate_trans_rmse_m", at(eval, {"ate", "translation_m", "rmse"}));
      putMetric(m, "ate_trans_median_m", at(eval, {"ate", "translation_m", "median"}));
      putMetric(m, "ate_trans_max_m", at(eval, {"ate", "translation_m", "max"}));
      putMetric(m, "ate_rot_rmse_deg", at(eval, {"ate", "rotation_deg", "rmse"}));
      putMetric(m, "eval_matched_poses", at(eval, {"matched"}));
    } else if (g == "rpe") {
      // No segment of rpe_delta fits in a short run: no value, rather than eval's zeros.
      const json& n = at(eval, {"rpe", "translation_m", "count"});
      if (n.is_number() && n.get<double>() > 0) {
        putMetric(m, "rpe_trans_rmse_m", at(eval, {"rpe", "translation_m", "rmse"}));
        putMetric(m, "rpe_rot_rmse_deg", at(eval, {"rpe", "rotation_deg", "rmse"}));
      }
    } else if (g == "real_time_factor") {
      putMetric(m, "real_time_factor", at(report, {"real_time_factor"}));
      putMetric(m, "input_duration_s", at(report, {"input_duration_s"}));
      putMetric(m, "run_wall_time_s", at(report, {"wall_time_s"}));
    } else if (g == "timing") {
      const json& t = at(report, {"timing_ms"});
      if (t.is_object()) {
        for (auto it = t.begin(); it != t.end(); ++it) {
          for (const char* s : {"median", "p95", "max"}) {
            putMetric(m, "timing_" + columnName(it.key()) + "_" + s + "_ms", at(it.value(), {s}));
          }
        }
      }
    } else if (g == "factors") {
      const json& f = at(report, {"factors"});
      if (f.is_object()) {
        for (auto it = f.begin(); it != f.end(); ++it) {
          for (const char* s : {"submitted", "accepted", "rejected"}) {
            putMetric(m, "factors_" + columnName(it.key()) + "_" + s, at(it.value(), {s}));
          }
        }
      }
    }
  }
  return m;
}

bool needsEval(const json& plan) {
  for (const auto& g : plan.at("metrics")) {
    if (g == "ate" || g == "rpe") return true;
  }
  return false;
}

}  // namespace

std::string Plan::jobDir(size_t i) const {
  return (fs::path(dir) / "jobs" / job(i).at("id").get<std::string>()).string();
}

std::string Plan::resultPath(size_t i) const { return jobDir(i) + "/result.json"; }

Plan writePlan(const std::string& out_dir, const SweepSpec& spec, const std::vector<Job>& jobs,
               const std::string& bag_cache, const std::string& binary) {
  Plan p;
  p.dir = fs::absolute(out_dir).lexically_normal().string();
  fs::create_directories(fs::path(p.dir) / "deployments");
  fs::create_directories(fs::path(p.dir) / "jobs");
  fs::create_directories(bag_cache);
  json overrides = json::array();
  for (const auto& o : spec.overrides) overrides.push_back(o.pointer);
  json j = {{"format", kPlanFormat},
            {"sweep_file", spec.file},
            {"name", spec.name},
            {"binary", binary},
            {"bag_cache", bag_cache},
            {"keep_bags", spec.keep_bags},
            {"metrics", spec.metrics},
            {"overrides", overrides},
            {"eval",
             {{"align", spec.eval.align},
              {"rpe_delta", spec.eval.rpe_delta},
              {"rpe_unit", spec.eval.rpe_unit},
              {"max_time_diff", spec.eval.max_time_diff}}},
            {"jobs", json::array()}};
  std::set<std::string> written;
  for (const auto& job : jobs) {
    // One file per distinct deployment text, named by the deployment and its content.
    const std::string dep_file = (fs::path(p.dir) / "deployments" /
                                  (job.deployment + "-" + fnv1aHex(job.deployment_json) + ".json"))
                                     .string();
    if (written.insert(dep_file).second) writeFileAtomically(dep_file, job.deployment_json + "\n");
    json jj = {{"index", job.index},
               {"id", job.id},
               {"deployment", job.deployment},
               {"input", job.input},
               {"input_type", job.input_type},
               {"seed", job.seed ? json(*job.seed) : json(nullptr)},
               {"overrides", job.override_values},
               {"deployment_file", dep_file},
               {"input_path", job.input_path},
               {"ground_truth", job.ground_truth},
               {"gt_format", job.gt_format},
               {"bag_key", job.bag_key},
               {"simulate", job.simulate},
               {"hash", job.hash}};
    j["jobs"].push_back(jj);
  }
  writeFileAtomically((fs::path(p.dir) / "plan.json").string(), j.dump(1) + "\n");
  p.doc = std::move(j);
  return p;
}

Plan loadPlan(const std::string& out_dir) {
  Plan p;
  p.dir = fs::absolute(out_dir).lexically_normal().string();
  const std::string path = (fs::path(p.dir) / "plan.json").string();
  if (!fs::exists(path)) {
    throw std::runtime_error("'" + p.dir +
                             "' holds no sweep (no plan.json; run `superodom sweep "
                             "SWEEP.json --out " +
                             out_dir + "` first)");
  }
  try {
    p.doc = json::parse(readText(path));
    if (p.doc.at("format").get<int>() != kPlanFormat) {
      throw std::runtime_error("plan format " + p.doc.at("format").dump() + ", expected " +
                               std::to_string(kPlanFormat));
    }
    (void)p.jobs().size();
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": not a sweep plan (" + e.what() + ")");
  }
  return p;
}

json readJobResult(const Plan& plan, size_t index) {
  json r = readJsonOrNull(plan.resultPath(index));
  if (!r.is_object() || r.value("hash", "") != plan.job(index).at("hash").get<std::string>())
    return nullptr;
  return r;
}

bool jobComplete(const Plan& plan, size_t index) {
  const json r = readJobResult(plan, index);
  if (r.is_null() || r.value("status", "") != "ok") return false;
  for (const auto& o : r.value("outputs", json::array())) {
    if (!fs::is_regular_file(fs::path(plan.jobDir(index)) / o.get<std::string>())) return false;
  }
  return true;
}

bool bagReady(const Plan& plan, size_t index) {
  const json& job = plan.job(index);
  return job.at("input_type") != "simulate" || bagValid(job);
}

int runTask(const std::string& out_dir, size_t index, std::ostream& err) {
  installStopHandlers();
  const Plan plan = loadPlan(out_dir);
  if (index >= plan.size()) {
    throw std::runtime_error("job index " + std::to_string(index) +
                             " out of range (the sweep in '" + plan.dir + "' has " +
                             std::to_string(plan.size()) + " jobs)");
  }
  const json& job = plan.job(index);
  const std::string bin = plan.doc.at("binary");
  const fs::path dir = plan.jobDir(index);
  // Stale outputs of an earlier, interrupted or failed attempt go first, the marker with them.
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto t_start = std::chrono::steady_clock::now();

  json result = {{"index", index},
                 {"id", job.at("id")},
                 {"hash", job.at("hash")},
                 {"status", "ok"},
                 {"exit_status", 0},
                 {"step", ""},
                 {"error", ""},
                 {"host", ""},
                 {"simulate_s", nullptr},
                 {"wall_time_s", 0.0},
                 {"metrics", json::object()},
                 {"outputs", json::array()}};
  char host[256] = {0};
  if (gethostname(host, sizeof(host) - 1) == 0) result["host"] = host;

  const auto interrupted = [&]() {
    const int sig = g_stop_signal;
    std::error_code ec;
    fs::remove_all(dir, ec);
    err << "sweep: job " << job.at("id").get<std::string>() << " interrupted by signal " << sig
        << "; its outputs were removed\n";
    return 128 + sig;
  };
  const auto fail = [&](const std::string& step, int status, const std::string& error) {
    result["status"] = "failed";
    result["step"] = step;
    result["exit_status"] = status;
    result["error"] =
        error.empty() ? step + " exited with status " + std::to_string(status) : error;
    result["wall_time_s"] = seconds(t_start);
    writeFileAtomically((dir / "result.json").string(), result.dump(2) + "\n");
    return 1;
  };
  const auto step = [&](const std::string& name, const std::vector<std::string>& argv,
                        const std::string& stdout_path) {
    SpawnOptions o;
    o.stdout_path = stdout_path.empty() ? (dir / (name + ".log")).string() : stdout_path;
    o.stderr_path = (dir / (name + (stdout_path.empty() ? ".log" : ".err"))).string();
    return runProcess(argv, o);
  };

  try {
    if (job.at("input_type") == "simulate") {
      const std::string bag = job.at("input_path");
      const std::string gt = job.at("ground_truth");
      FileLock lock(bag + ".lock");
      if (!bagValid(job)) {
        const auto t_sim = std::chrono::steady_clock::now();
        const json& s = job.at("simulate");
        const std::string bag_tmp = bag + ".partial." + std::to_string(getpid());
        const std::string gt_tmp = gt + ".partial." + std::to_string(getpid());
        std::vector<std::string> argv = {bin,          "simulate",
                                         "--scenario", s.at("scenario"),
                                         "--seed",     std::to_string(s.at("seed").get<uint64_t>()),
                                         "--out",      bag_tmp,
                                         "--gt",       gt_tmp};
        if (s.at("duration_s").get<double>() > 0) {
          std::ostringstream d;
          d.precision(17);
          d << s.at("duration_s").get<double>();
          argv.insert(argv.end(), {"--duration", d.str()});
        }
        if (!s.at("motion").get<std::string>().empty())
          argv.insert(argv.end(), {"--motion", s.at("motion")});
        for (const char* sensor : {"lidar", "camera", "wheel", "gnss"}) {
          if (!s.at("sensors").at(sensor).get<bool>())
            argv.push_back(std::string("--no-") + sensor);
        }
        const int st = step("simulate", argv, "");
        if (st != 0 || g_stop_signal) {
          // The simulator's own temporary files too (<name>.tmp.<pid>, left when it was
          // stopped by a signal): every file whose name starts with a temporary name.
          std::error_code ec;
          for (const std::string& tmp : {bag_tmp, gt_tmp}) {
            const fs::path t(tmp);
            const std::string stem = t.filename().string();
            for (const auto& e : fs::directory_iterator(t.parent_path(), ec))
              if (e.path().filename().string().rfind(stem, 0) == 0) fs::remove(e.path(), ec);
          }
          if (g_stop_signal) return interrupted();
          return fail("simulate", st, lastLine((dir / "simulate.log").string()));
        }
        fs::rename(gt_tmp, gt);
        fs::rename(bag_tmp, bag);
        writeFileAtomically(bag + ".json", json({{"simulate", s}}).dump(2) + "\n");
        result["simulate_s"] = seconds(t_sim);
      }
    }
    if (g_stop_signal) return interrupted();

    const auto t_run = std::chrono::steady_clock::now();
    const int st = step("run",
                        {bin, "run", job.at("deployment_file"), "--input", job.at("input_path"),
                         "--out", (dir / "out").string(), "--quiet"},
                        "");
    if (g_stop_signal) return interrupted();
    if (st != 0) return fail("run", st, lastLine((dir / "run.log").string()));
    // The run's outputs are read only as a complete set (core/io/output_set.h).
    const std::string set_problem = outputSetProblem((dir / "out").string());
    if (!set_problem.empty()) return fail("run", 1, set_problem);
    result["outputs"] = {"out/trajectory.tum", "out/report.json"};
    json eval = json::object();
    if (needsEval(plan.doc)) {
      const json& e = plan.doc.at("eval");
      std::ostringstream delta, tol;
      delta.precision(17);
      tol.precision(17);
      delta << e.at("rpe_delta").get<double>();
      tol << e.at("max_time_diff").get<double>();
      const std::string eval_tmp = (dir / "eval.json.partial").string();
      const int est = step("eval",
                           {bin, "eval", "--est", (dir / "out/trajectory.tum").string(), "--gt",
                            job.at("ground_truth"), "--format", job.at("gt_format"), "--align",
                            e.at("align"), "--rpe-delta", delta.str(), "--rpe-unit",
                            e.at("rpe_unit"), "--max-time-diff", tol.str(), "--json"},
                           eval_tmp);
      if (g_stop_signal) return interrupted();
      if (est != 0) return fail("eval", est, lastLine((dir / "eval.err").string()));
      fs::rename(eval_tmp, dir / "eval.json");
      eval = json::parse(readText((dir / "eval.json").string()));
      result["outputs"].push_back("eval.json");
    }
    const json report = json::parse(readText((dir / "out/report.json").string()));
    result["metrics"] =
        extractMetrics(plan.doc.at("metrics").get<std::vector<std::string>>(), eval, report);
    result["run_s"] = seconds(t_run);
    result["wall_time_s"] = seconds(t_start);
    writeFileAtomically((dir / "result.json").string(), result.dump(2) + "\n");
  } catch (const std::exception& e) {
    if (g_stop_signal) return interrupted();
    return fail("task", 1, e.what());
  }

  // A bag nobody needs any more goes when the sweep does not keep bags: every job of this bag
  // has a result (ok or failed). Checked under the bag's lock so that no job is reading it.
  if (job.at("input_type") == "simulate" && !plan.doc.at("keep_bags").get<bool>()) {
    const std::string bag = job.at("input_path");
    FileLock lock(bag + ".lock");
    bool all_done = true;
    for (size_t k = 0; k < plan.size() && all_done; ++k) {
      if (plan.job(k).at("bag_key") == job.at("bag_key") && readJobResult(plan, k).is_null())
        all_done = false;
    }
    if (all_done) {
      std::error_code ec;
      fs::remove(bag + ".json", ec);
      fs::remove(bag, ec);
      fs::remove(job.at("ground_truth").get<std::string>(), ec);
    }
  }
  return 0;
}

}  // namespace superodom::sweep
