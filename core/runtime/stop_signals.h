// Graceful stop of a front end's input loop on SIGINT/SIGTERM. The handler only records the
// signal in an atomic and writes one byte to a self-pipe (both async-signal-safe); the loop
// polls requested() and paces itself with sleepUntil(), which the pipe wakes at once. A second
// signal ends the process immediately: the handler discards the output sets of this process
// that are not publishing (core/io/output_set.h), restores the default action and re-raises,
// so nothing half-written is left under an output's name.
#pragma once

#include <chrono>

namespace superodom {

class StopSignals {
 public:
  // Installs the handlers for SIGINT and SIGTERM; the destructor restores the previous ones.
  // One instance at a time per process.
  StopSignals();
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

  bool requested() const { return signal() != 0; }
  int signal() const;  // the first signal received, 0 if none
  // Waits until `deadline` or a stop request; false if stopped.
  bool sleepUntil(std::chrono::steady_clock::time_point deadline) const;
};

// "SIGINT", "SIGTERM", or "signal".
const char* signalName(int sig);

}  // namespace superodom
