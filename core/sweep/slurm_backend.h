// The Slurm backend: the incomplete jobs of a plan as one job array (`sbatch --array`), one
// task per job, each task `superodom sweep --run-task OUT INDEX`. OUT must be on a path every
// node sees; a node needs nothing but Slurm and the superodom binary (at the same path).
#pragma once

#include "core/sweep/plan.h"

#include <ostream>
#include <string>
#include <vector>

namespace superodom::sweep {

struct SlurmOptions {
  std::string partition;   // empty: the cluster's default partition
  std::string time_limit;  // sbatch --time, empty: the partition's default
  int cpus_per_job = 1;    // sbatch --cpus-per-task
  bool wait = true;        // wait for the array to leave the queue, then collect
  double poll_interval_s = 2.0;
};

// Checks that sbatch, squeue and sinfo are installed and that the controller answers (and
// knows the partition, if one is given). Throws std::runtime_error with the reason.
void checkSlurm(const SlurmOptions& options);

// Throws when the array this output directory last submitted (OUT/slurm/job_id) is still in the
// queue: submitting again would run its jobs twice.
void checkNoActiveArray(const std::string& out_dir);

// "0-3,5,7-9" for sorted, unique indices.
std::string arrayRanges(const std::vector<size_t>& indices);

// Writes OUT/slurm/array.sh for `indices` and submits it. Returns the Slurm job id.
std::string submitSlurmArray(const Plan& plan, const std::vector<size_t>& indices,
                             const SlurmOptions& options, std::ostream& err);

// Polls squeue until job `job_id` has left the queue, printing progress (results written so
// far) like the local backend. A stop signal cancels the array (scancel) and returns false.
bool waitForSlurm(const Plan& plan, const std::string& job_id, const std::vector<size_t>& indices,
                  const SlurmOptions& options, std::ostream& err);

}  // namespace superodom::sweep
