#include "core/sweep/slurm_backend.h"

#include "core/io/atomic_file.h"
#include "core/sweep/local_backend.h"
#include "core/sweep/process.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <sys/stat.h>
#include <unistd.h>

namespace superodom::sweep {

namespace fs = std::filesystem;

namespace {

struct Captured {
  int status;
  std::string out;  // stdout and stderr
};

// Runs a Slurm client command with a time limit (a controller that does not answer must not
// hang the sweep), output captured through a file in `dir`.
Captured capture(const std::vector<std::string>& argv, const std::string& dir,
                 double timeout_s = 60.0) {
  fs::create_directories(dir);
  const std::string out = (fs::path(dir) / (".capture." + std::to_string(getpid()))).string();
  SpawnOptions o;
  o.stdout_path = out;
  o.stderr_path = out;
  Captured c;
  c.status = runProcess(argv, o, 2.0, timeout_s);
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  c.out = ss.str();
  std::error_code ec;
  fs::remove(out, ec);
  while (!c.out.empty() && (c.out.back() == '\n' || c.out.back() == '\r')) c.out.pop_back();
  return c;
}

std::string require(const std::string& program) {
  const std::string p = findInPath(program);
  if (p.empty()) {
    throw std::runtime_error("Slurm is not installed: '" + program +
                             "' is not in PATH (install slurm-client, or use --backend local)");
  }
  return p;
}

std::string shellQuote(const std::string& s) {
  std::string o = "'";
  for (char c : s) {
    if (c == '\'') {
      o += "'\\''";
    } else {
      o += c;
    }
  }
  return o + "'";
}

std::string scratchDir() {
  const char* t = std::getenv("TMPDIR");
  return (fs::path(t && *t ? t : "/tmp") / ("superodom-slurm-" + std::to_string(getuid())))
      .string();
}

}  // namespace

void checkSlurm(const SlurmOptions& o) {
  const std::string sinfo = require("sinfo");
  require("sbatch");
  require("squeue");
  require("scancel");
  if (o.cpus_per_job < 1) throw std::runtime_error("--cpus-per-job must be >= 1");
  const Captured c = capture({sinfo, "-h", "-o", "%P"}, scratchDir(), 30.0);
  if (c.status != 0) {
    throw std::runtime_error("Slurm is not reachable: sinfo exited with status " +
                             std::to_string(c.status) + (c.out.empty() ? "" : ": " + c.out));
  }
  if (!o.partition.empty()) {
    std::istringstream in(c.out);
    std::string p;
    bool found = false;
    std::string known;
    while (in >> p) {
      if (!p.empty() && p.back() == '*') p.pop_back();  // the default partition
      found = found || p == o.partition;
      known += (known.empty() ? "" : ", ") + p;
    }
    if (!found) {
      throw std::runtime_error("Slurm has no partition '" + o.partition +
                               "' (partitions: " + known + ")");
    }
  }
}

void checkNoActiveArray(const std::string& out_dir) {
  std::ifstream in(fs::path(out_dir) / "slurm" / "job_id");
  std::string id;
  if (!(in >> id)) return;
  const Captured q = capture({require("squeue"), "-h", "-j", id, "-o", "%i"}, scratchDir(), 30.0);
  if (q.status == 0 && q.out.find_first_not_of(" \t\n") != std::string::npos) {
    throw std::runtime_error("Slurm job " + id + " of '" + out_dir +
                             "' is still queued or running; wait for it (then --collect) or "
                             "scancel " +
                             id + " before submitting again");
  }
}

std::string arrayRanges(const std::vector<size_t>& idx) {
  std::string s;
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j + 1 < idx.size() && idx[j + 1] == idx[j] + 1) ++j;
    if (!s.empty()) s += ",";
    s += std::to_string(idx[i]);
    if (j > i) s += "-" + std::to_string(idx[j]);
    i = j + 1;
  }
  return s;
}

std::string submitSlurmArray(const Plan& plan, const std::vector<size_t>& indices,
                             const SlurmOptions& o, std::ostream& err) {
  const fs::path dir = fs::path(plan.dir) / "slurm";
  fs::create_directories(dir);
  std::ostringstream sh;
  sh << "#!/bin/sh\n"
     << "# superodom sweep " << plan.doc.at("name").get<std::string>() << ": one task per job of "
     << plan.dir << "/plan.json\n"
     << "#SBATCH --job-name=sod-" << plan.doc.at("name").get<std::string>() << "\n"
     << "#SBATCH --array=" << arrayRanges(indices) << "\n"
     << "#SBATCH --ntasks=1\n"
     << "#SBATCH --cpus-per-task=" << o.cpus_per_job << "\n"
     << "#SBATCH --output=" << (dir / "task_%a.log").string() << "\n";
  if (!o.partition.empty()) sh << "#SBATCH --partition=" << o.partition << "\n";
  if (!o.time_limit.empty()) sh << "#SBATCH --time=" << o.time_limit << "\n";
  sh << "exec " << shellQuote(plan.doc.at("binary")) << " sweep --run-task " << shellQuote(plan.dir)
     << " \"$SLURM_ARRAY_TASK_ID\"\n";
  const std::string script = (dir / "array.sh").string();
  writeFileAtomically(script, sh.str());
  chmod(script.c_str(), 0755);
  const Captured c = capture({require("sbatch"), "--parsable", script}, dir.string(), 120.0);
  if (c.status != 0) {
    throw std::runtime_error("sbatch failed (status " + std::to_string(c.status) + "): " + c.out);
  }
  // --parsable prints "jobid" or "jobid;cluster" (possibly after warnings on other lines).
  std::string id = c.out.substr(
      c.out.find_last_of('\n') == std::string::npos ? 0 : c.out.find_last_of('\n') + 1);
  id = id.substr(0, id.find(';'));
  if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos) {
    throw std::runtime_error("sbatch printed no job id: " + c.out);
  }
  writeFileAtomically((dir / "job_id").string(), id + "\n");
  err << "sweep " << plan.doc.at("name").get<std::string>() << ": submitted Slurm job " << id
      << " (array of " << indices.size() << " task(s), " << script << ")\n";
  return id;
}

bool waitForSlurm(const Plan& plan, const std::string& job_id, const std::vector<size_t>& indices,
                  const SlurmOptions& o, std::ostream& err) {
  installStopHandlers();
  const std::string squeue = require("squeue");
  const std::string dir = (fs::path(plan.dir) / "slurm").string();
  const auto t0 = std::chrono::steady_clock::now();
  auto last = t0 - std::chrono::hours(1);
  const bool tty = isatty(2) != 0;
  int failures = 0;
  for (;;) {
    if (g_stop_signal) {
      err << "\nsweep: signal " << g_stop_signal << ": cancelling Slurm job " << job_id << "\n";
      g_stop_signal = 0;  // let scancel itself run
      capture({require("scancel"), job_id}, dir, 30.0);
      return false;
    }
    const Captured q = capture({squeue, "-h", "-j", job_id, "-o", "%i %T"}, dir, 30.0);
    if (q.status != 0) {
      // squeue refuses a job id that has left the controller's memory: that means done too.
      if (q.out.find("Invalid job id") != std::string::npos) break;
      if (++failures >= 10) {
        throw std::runtime_error("Slurm is not reachable while waiting for job " + job_id + ": " +
                                 q.out);
      }
    } else {
      failures = 0;
      if (q.out.find_first_not_of(" \t\n") == std::string::npos) break;
    }
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (std::chrono::steady_clock::now() - last > std::chrono::seconds(tty ? 1 : 30)) {
      size_t ok = 0, failed = 0;
      for (size_t i : indices) {
        const auto r = readJobResult(plan, i);
        if (r.is_null()) continue;
        (r.value("status", "") == "ok" ? ok : failed)++;
      }
      char b[200];
      std::snprintf(b, sizeof(b), "[%zu/%zu] Slurm job %s: ok %zu, failed %zu, elapsed %s",
                    ok + failed, indices.size(), job_id.c_str(), ok, failed,
                    formatDuration(el).c_str());
      err << (tty ? "\r" : "") << b << (tty ? "\033[K" : "\n") << std::flush;
      last = std::chrono::steady_clock::now();
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(o.poll_interval_s));
  }
  if (tty) err << "\n";
  return true;
}

}  // namespace superodom::sweep
