// `superodom run`: one deployment over its input, from the source through the plugins and the
// estimator to the output files.
#pragma once

#include <iosfwd>
#include <string>

namespace superodom {

struct RunOptions {
  std::string config;    // deployment JSON
  std::string input;     // overrides source.path when not empty
  std::string out_dir;   // overrides output.directory when not empty
  std::string mode;      // overrides estimator.mode when not empty
  double rate = 1.0;     // realtime mode: input seconds per wall second (0 = as fast as possible)
  bool quiet = false;    // no progress line
  bool verbose = false;  // plugin info/debug logs too
};

// Returns the process exit status (0 on success). Throws on configuration, plugin or input
// errors (the CLI prints them as one line); no half-written output file is left behind.
int runDeployment(const RunOptions& options, std::ostream& out, std::ostream& err);

}  // namespace superodom
