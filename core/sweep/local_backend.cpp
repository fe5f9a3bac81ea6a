#include "core/sweep/local_backend.h"

#include "core/sweep/process.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

namespace superodom::sweep {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string formatDuration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  char b[32];
  if (t >= 3600) {
    std::snprintf(b, sizeof(b), "%ldh%02ldm", t / 3600, (t % 3600) / 60);
  } else if (t >= 60) {
    std::snprintf(b, sizeof(b), "%ldm%02lds", t / 60, t % 60);
  } else {
    std::snprintf(b, sizeof(b), "%lds", t);
  }
  return b;
}

namespace {

struct Running {
  size_t index;
  std::string bag_key;  // non-empty while this job may be making its bag
  Clock::time_point start;
};

double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

}  // namespace

LocalRunStats runLocal(const Plan& plan, int workers, std::ostream& err, double report_interval_s) {
  LocalRunStats stats;
  stats.total = plan.size();
  std::vector<size_t> todo;
  for (size_t i = 0; i < plan.size(); ++i) {
    if (jobComplete(plan, i)) {
      ++stats.skipped;
    } else {
      todo.push_back(i);
    }
  }
  err << "sweep " << plan.doc.at("name").get<std::string>() << ": " << stats.total << " jobs, "
      << stats.skipped << " complete, " << todo.size() << " to run with " << workers
      << " worker(s)\n";
  if (todo.empty()) return stats;

  installStopHandlers();
  const bool tty = isatty(2) != 0;
  const std::string bin = plan.doc.at("binary");
  const auto t0 = Clock::now();
  auto last_report = t0;
  std::map<pid_t, Running> running;
  std::vector<bool> started(plan.size(), false);
  size_t finished = 0;

  const auto progress = [&](bool force) {
    const double el = since(t0);
    const size_t remaining = todo.size() - finished;
    // ETA from this run's pace: finished jobs per wall second, all workers together.
    const double eta = finished > 0 ? el / static_cast<double>(finished) * remaining : NAN;
    char b[256];
    std::snprintf(b, sizeof(b), "[%zu/%zu] ok %zu, failed %zu, running %zu, elapsed %s, ETA %s",
                  stats.skipped + finished, stats.total, stats.skipped + stats.ok, stats.failed,
                  running.size(), formatDuration(el).c_str(),
                  finished > 0 ? formatDuration(eta).c_str() : "?");
    if (tty) {
      if (!force && since(last_report) < 0.5) return;
      err << "\r" << b << "\033[K" << std::flush;
      last_report = Clock::now();
    } else if (force || since(last_report) >= report_interval_s) {
      err << b << "\n" << std::flush;
      last_report = Clock::now();
    }
  };

  const auto start = [&](size_t i) {
    SpawnOptions o;
    o.new_process_group = true;       // so that a stop reaches the task and the step it runs
    o.parent_death_signal = SIGTERM;  // the task removes its partial outputs and stops its step
    const fs::path log_dir = fs::path(plan.dir) / "logs";
    fs::create_directories(log_dir);
    o.stdout_path = (log_dir / ("task_" + std::to_string(i) + ".log")).string();
    o.stderr_path = o.stdout_path;
    const pid_t pid = spawnProcess({bin, "sweep", "--run-task", plan.dir, std::to_string(i)}, o);
    Running r{i, bagReady(plan, i) ? "" : plan.job(i).at("bag_key").get<std::string>(),
              Clock::now()};
    running[pid] = r;
    started[i] = true;
  };

  // The next job to start: the first one not started whose bag is not being made right now by
  // a running job (that job's worker would only wait on the bag's lock).
  const auto pick = [&]() -> long {
    for (size_t i : todo) {
      if (started[i]) continue;
      const std::string key = plan.job(i).at("bag_key");
      bool busy = false;
      if (!key.empty()) {
        for (const auto& [pid, r] : running) busy = busy || r.bag_key == key;
      }
      if (!busy) return static_cast<long>(i);
    }
    return -1;
  };

  progress(true);
  while (finished < todo.size()) {
    if (g_stop_signal) break;
    while (static_cast<int>(running.size()) < workers) {
      const long i = pick();
      if (i < 0) break;
      start(static_cast<size_t>(i));
    }
    // Running jobs that made their bag no longer block the others of that bag.
    for (auto& [pid, r] : running) {
      if (!r.bag_key.empty() && bagReady(plan, r.index)) r.bag_key.clear();
    }
    int st = 0;
    const pid_t pid = waitpid(-1, &st, WNOHANG);
    if (pid > 0 && running.count(pid)) {
      const Running r = running[pid];
      running.erase(pid);
      ++finished;
      const auto result = readJobResult(plan, r.index);
      const std::string id = plan.job(r.index).at("id");
      if (!result.is_null() && result.value("status", "") == "ok") {
        ++stats.ok;
      } else {
        ++stats.failed;
        std::string why = result.is_null()
                              ? "the task exited with status " + std::to_string(exitStatusOf(st)) +
                                    " without a result (see " + plan.dir + "/logs/task_" +
                                    std::to_string(r.index) + ".log)"
                              : result.value("step", "") + ": " + result.value("error", "");
        if (tty) err << "\r\033[K";
        err << "failed: " << id << ": " << why << "\n";
      }
      progress(false);
      continue;
    }
    progress(false);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  if (g_stop_signal) {
    stats.interrupted = true;
    if (tty) err << "\n";
    err << "sweep: signal " << g_stop_signal << ": stopping " << running.size()
        << " running job(s)\n";
    for (const auto& [pid, r] : running) kill(-pid, SIGTERM);
    const auto t_stop = Clock::now();
    while (!running.empty()) {
      int st = 0;
      const pid_t pid = waitpid(-1, &st, WNOHANG);
      if (pid > 0 && running.count(pid)) {
        // A job that had just finished keeps its result; any other job's partial outputs go
        // (the task removes them itself on SIGTERM; this covers a task that could not).
        const size_t i = running[pid].index;
        running.erase(pid);
        if (jobComplete(plan, i)) {
          ++stats.ok;
        } else {
          std::error_code ec;
          fs::remove_all(plan.jobDir(i), ec);
        }
        continue;
      }
      if (since(t_stop) > 10.0) {
        for (const auto& [p, r] : running) kill(-p, SIGKILL);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  } else {
    progress(true);
    if (tty) err << "\n";
  }
  stats.wall_s = since(t0);
  return stats;
}

}  // namespace superodom::sweep
