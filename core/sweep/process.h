// Child processes for the sweep: start the superodom binary with its output in files, wait for
// it, stop it. POSIX only (fork/exec, process groups, Linux's parent-death signal).
#pragma once

#include <csignal>
#include <string>
#include <vector>

#include <sys/types.h>

namespace superodom::sweep {

// Set by the handlers installed with installStopHandlers() (SIGINT, SIGTERM, SIGHUP).
extern volatile std::sig_atomic_t g_stop_signal;

// Installs handlers that record the signal in g_stop_signal. They do not restart interrupted
// system calls, so a blocking wait returns with EINTR and the caller can stop its children.
void installStopHandlers();

struct SpawnOptions {
  std::string stdout_path, stderr_path;  // empty: /dev/null
  bool new_process_group = false;        // the child leads a group of its own (kill -pgid)
  int parent_death_signal = SIGKILL;     // sent to the child when this process dies
};

// Starts argv[0] (a path) with argv. Throws std::runtime_error when fork fails; an exec failure
// shows as exit status 127 with the reason in the stderr file.
pid_t spawnProcess(const std::vector<std::string>& argv, const SpawnOptions& options);

// Exit status as a shell reports it: the exit code, or 128 + the signal that ended the process.
int exitStatusOf(int wait_status);

// Runs argv to completion. If a stop signal arrives meanwhile, or the child runs longer than
// `timeout_s` (0 = no limit), it is sent SIGTERM (and SIGKILL after `kill_grace_s`) and the
// function still waits for it; returns its exit status.
int runProcess(const std::vector<std::string>& argv, const SpawnOptions& options,
               double kill_grace_s = 5.0, double timeout_s = 0.0);

// The full path of `program` found in $PATH, or "" when it is not there.
std::string findInPath(const std::string& program);

// The absolute path of the running executable (/proc/self/exe).
std::string selfExecutable();

}  // namespace superodom::sweep
