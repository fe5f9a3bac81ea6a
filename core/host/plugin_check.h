// Plugin conformance checker (`superodom plugin-check LIB`), also usable by third parties from
// their own tests. It drives a plugin through its whole lifecycle on a synthetic, physically
// consistent world (a box room, a smooth trajectory, every measurement kind the plugin
// consumes) with a host that answers from the true motion, and checks the ABI's contract.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

namespace superodom {

struct PluginCheckOptions {
  std::string library;        // id, file name or path (resolved like a deployment's library)
  std::string params = "{}";  // JSON text handed to create()
  double duration_s = 4.0;    // synthetic input time
  std::vector<std::string> plugin_paths;
  // The plugin runs in a child process (core/host/plugin_process.h), so that a crash, an exit()
  // or a hang is a FAIL line naming the plugin rather than the end of the check. in_process
  // runs it in this process instead (e.g. under a debugger).
  bool in_process = false;
  double call_timeout_s = 5.0;  // a call that has not returned after this long is a hang [s]
  // Feeding stops after this much wall time per run (a FAIL: too slow) [s]; 0: the larger of
  // 60 s and 10x the synthetic duration.
  double time_limit_s = 0.0;
};

struct PluginCheckLine {
  enum class Verdict { kPass, kWarn, kFail } verdict;
  std::string check;
  std::string detail;
};

struct PluginCheckResult {
  std::vector<PluginCheckLine> lines;
  size_t factors = 0;
  bool passed() const;
};

// Never throws: load and create failures are reported as FAIL lines.
PluginCheckResult runPluginCheck(const PluginCheckOptions& options);
void printPluginCheck(const PluginCheckResult& result, std::ostream& out);

}  // namespace superodom
