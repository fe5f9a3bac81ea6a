// `superodom sweep` as a library function (the CLI parses the flags into SweepOptions).
#pragma once

#include "core/sweep/slurm_backend.h"

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace superodom::sweep {

struct SweepOptions {
  std::string sweep_file;
  std::string out_dir;
  int workers = 1;                // -j
  std::string backend = "local";  // local | slurm
  SlurmOptions slurm;
  std::string bag_cache;  // overrides the sweep file's bag_cache
  bool dry_run = false;   // validate, list the jobs, run nothing
  // A slice of the grid: these seeds replace the seeds of every simulated input (the jobs are
  // the same jobs as in the full grid, so a slice's results count for the full sweep's resume).
  std::vector<uint64_t> seeds;
  std::string collect_dir;
  std::string run_task_dir;
  long run_task_index = -1;
};

// Exit status: 0 every job ok; 3 some jobs failed or have no result (the results are written
// all the same); 1 bad input (nothing ran); 130/143 stopped by a signal.
int runSweep(const SweepOptions& options, std::ostream& out, std::ostream& err);

}  // namespace superodom::sweep
