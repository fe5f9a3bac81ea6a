#include "core/sweep/sweep_command.h"

#include "core/sweep/local_backend.h"
#include "core/sweep/plan.h"
#include "core/sweep/process.h"
#include "core/sweep/results.h"
#include "core/sweep/sweep_spec.h"

#include <filesystem>
#include <iomanip>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace superodom::sweep {

namespace fs = std::filesystem;

namespace {

int collectAndWrite(const Plan& plan, std::ostream& out, std::ostream& err) {
  const SweepResults r = collectResults(plan);
  writeResults(plan, r, out);
  if (r.failed + r.missing > 0) {
    err << "sweep: " << r.failed << " job(s) failed, " << r.missing << " without a result\n";
    return 3;
  }
  return 0;
}

// One sweep at a time per output directory (the lock goes with the process).
void lockOutDir(const std::string& dir) {
  const std::string path = (fs::path(dir) / ".sweep.lock").string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot create '" + path + "'");
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    throw std::runtime_error("another `superodom sweep` is running on '" + dir + "'");
  }
}

}  // namespace

int runSweep(const SweepOptions& o, std::ostream& out, std::ostream& err) {
  if (!o.run_task_dir.empty()) {
    if (o.run_task_index < 0) throw std::runtime_error("--run-task needs DIR and INDEX");
    return runTask(o.run_task_dir, static_cast<size_t>(o.run_task_index), err);
  }
  if (!o.collect_dir.empty()) return collectAndWrite(loadPlan(o.collect_dir), out, err);

  if (o.sweep_file.empty()) throw std::runtime_error("give SWEEP.json (or --collect DIR)");
  if (o.out_dir.empty()) throw std::runtime_error("--out DIR is required");
  if (o.workers < 1) throw std::runtime_error("-j must be >= 1");
  if (o.backend != "local" && o.backend != "slurm") {
    throw std::runtime_error("unknown --backend '" + o.backend + "' (expected local or slurm)");
  }
  // Everything that can be wrong with the input is found here, before anything runs.
  SweepSpec spec = loadSweepSpec(o.sweep_file);
  if (!o.seeds.empty()) {
    for (auto& in : spec.inputs) {
      if (in.type == "simulate") in.seeds = o.seeds;
    }
  }
  const std::string out_dir = fs::absolute(o.out_dir).lexically_normal().string();
  const std::string bag_cache = !o.bag_cache.empty()
                                    ? fs::absolute(o.bag_cache).lexically_normal().string()
                                : !spec.bag_cache.empty() ? spec.bag_cache
                                                          : (fs::path(out_dir) / "bags").string();
  const std::vector<Job> jobs = expandGrid(spec, bag_cache);
  if (o.backend == "slurm") {
    checkSlurm(o.slurm);
    checkNoActiveArray(out_dir);
  }

  if (o.dry_run) {
    out << "sweep " << spec.name << ": " << jobs.size() << " jobs (" << spec.deployments.size()
        << " deployment(s) x " << spec.inputs.size() << " input(s)";
    if (!spec.overrides.empty()) out << " x " << spec.overrides.size() << " override axis/axes";
    out << ")\n";
    for (const auto& j : jobs) {
      out << std::setw(5) << j.index << "  " << j.id << "  " << j.hash << "\n";
    }
    return 0;
  }

  fs::create_directories(out_dir);
  lockOutDir(out_dir);
  const Plan plan = writePlan(out_dir, spec, jobs, bag_cache, selfExecutable());

  if (o.backend == "local") {
    const LocalRunStats s = runLocal(plan, o.workers, err);
    if (s.interrupted) {
      size_t done = 0;
      for (size_t i = 0; i < plan.size(); ++i) done += jobComplete(plan, i) ? 1 : 0;
      err << "sweep: interrupted; " << done << " of " << plan.size()
          << " jobs are complete. Run the same command again to run the rest.\n";
      return 128 + (g_stop_signal ? g_stop_signal : 2);
    }
    return collectAndWrite(plan, out, err);
  }

  std::vector<size_t> todo;
  for (size_t i = 0; i < plan.size(); ++i) {
    if (!jobComplete(plan, i)) todo.push_back(i);
  }
  err << "sweep " << spec.name << ": " << plan.size() << " jobs, " << plan.size() - todo.size()
      << " complete\n";
  if (!todo.empty()) {
    const std::string id = submitSlurmArray(plan, todo, o.slurm, err);
    if (!o.slurm.wait) {
      out << "submitted Slurm job " << id << "; when it has finished: superodom sweep --collect "
          << out_dir << "\n";
      return 0;
    }
    if (!waitForSlurm(plan, id, todo, o.slurm, err)) {
      err << "sweep: interrupted; the Slurm job was cancelled. Run the same command again to "
             "run the rest.\n";
      return 130;
    }
  }
  return collectAndWrite(plan, out, err);
}

}  // namespace superodom::sweep
