// The expanded sweep on disk, and one job run from it. `superodom sweep` writes OUT/plan.json
// (every job's full definition, the binary, the bag cache); a job then needs nothing but the
// output directory and its index (`superodom sweep --run-task OUT INDEX`), on this machine or
// on a Slurm node that shares the directory.
//
// Layout of OUT (docs/sweep.md):
//   plan.json                   the jobs
//   deployments/<name>.json     each distinct deployment a job runs (overrides applied)
//   jobs/<id>/                  per job: out/ (superodom run), eval.json, *.log, result.json
//   bags/                       simulated bags and their ground truth (unless bag_cache is set)
//   results.csv results.json summary.md plots/
#pragma once

#include "core/sweep/sweep_spec.h"

#include <nlohmann/json.hpp>

#include <ostream>
#include <string>
#include <vector>

namespace superodom::sweep {

struct Plan {
  std::string dir;  // absolute output directory
  nlohmann::json doc;
  const nlohmann::json& jobs() const { return doc.at("jobs"); }
  size_t size() const { return jobs().size(); }
  const nlohmann::json& job(size_t i) const { return jobs().at(i); }
  std::string jobDir(size_t i) const;
  std::string resultPath(size_t i) const;
};

// Writes OUT/plan.json and OUT/deployments/ for the expanded grid (atomically), returns it.
Plan writePlan(const std::string& out_dir, const SweepSpec& spec, const std::vector<Job>& jobs,
               const std::string& bag_cache, const std::string& binary);
// Reads OUT/plan.json; throws std::runtime_error naming the file.
Plan loadPlan(const std::string& out_dir);

// A job is complete when its result.json says "ok", carries the job's definition hash, and
// every output it lists exists. A failed job (status "failed") is not complete: a rerun redoes
// it. Anything else (no marker, another hash, a missing output) means "run it".
bool jobComplete(const Plan& plan, size_t index);
// The job's result.json, or null when there is none or its hash is not the job's.
nlohmann::json readJobResult(const Plan& plan, size_t index);

// True when the job's simulated bag (if any) is in the cache and valid.
bool bagReady(const Plan& plan, size_t index);

// Runs job `index`: clears its directory, simulates the bag unless cached (under a lock shared
// by every job of that bag), runs the deployment, evaluates, and writes result.json last.
// A failing step is recorded in result.json (status "failed", the step, its exit status and
// error line) and returns 1. A stop signal (SIGINT/SIGTERM/SIGHUP) kills the running step,
// removes the job's directory and returns 128 + signal. Returns 0 on success.
int runTask(const std::string& out_dir, size_t index, std::ostream& err);

}  // namespace superodom::sweep
