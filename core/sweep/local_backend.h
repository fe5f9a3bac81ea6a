// The local backend: up to N jobs at a time, each a `superodom sweep --run-task OUT INDEX`
// child in its own process group, with a progress line and a clean stop on SIGINT/SIGTERM.
#pragma once

#include "core/sweep/plan.h"

#include <ostream>
#include <string>

namespace superodom::sweep {

struct LocalRunStats {
  size_t total = 0, skipped = 0, ok = 0, failed = 0;
  bool interrupted = false;
  double wall_s = 0.0;
};

// Runs every incomplete job of `plan` with `workers` parallel workers. A job whose simulated bag
// is being made by a running job is held back while others can start, so that workers do not
// queue on one bag. Progress goes to `err`: redrawn in place on a terminal, else one line at
// most every `report_interval_s` seconds (and a line for each failed job).
LocalRunStats runLocal(const Plan& plan, int workers, std::ostream& err,
                       double report_interval_s = 30.0);

// "1h02m", "3m05s", "12s".
std::string formatDuration(double seconds);

}  // namespace superodom::sweep
