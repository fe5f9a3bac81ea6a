#include "core/sweep/process.h"

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <thread>

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

namespace superodom::sweep {

volatile std::sig_atomic_t g_stop_signal = 0;

namespace {

void onStopSignal(int sig) { g_stop_signal = sig; }

// Only async-signal-safe calls between fork and exec.
[[noreturn]] void execChild(const std::vector<std::string>& argv, const SpawnOptions& o,
                            pid_t parent) {
  if (o.new_process_group) setpgid(0, 0);
  prctl(PR_SET_PDEATHSIG, o.parent_death_signal);
  if (getppid() != parent) _exit(128 + o.parent_death_signal);  // the parent died already
  for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGPIPE}) signal(sig, SIG_DFL);
  sigset_t none;
  sigemptyset(&none);
  sigprocmask(SIG_SETMASK, &none, nullptr);
  const int in = open("/dev/null", O_RDONLY);
  if (in >= 0) dup2(in, 0);
  const auto redirect = [](const std::string& path, int fd) {
    const int f = path.empty() ? open("/dev/null", O_WRONLY)
                               : open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (f >= 0) dup2(f, fd);
  };
  redirect(o.stdout_path, 1);
  if (!o.stderr_path.empty() && o.stderr_path == o.stdout_path) {
    dup2(1, 2);  // one file, one offset: the two streams interleave instead of overwriting
  } else {
    redirect(o.stderr_path, 2);
  }
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  execv(args[0], args.data());
  const char* msg = "cannot execute the program: ";
  (void)!write(2, msg, strlen(msg));
  (void)!write(2, args[0], strlen(args[0]));
  (void)!write(2, "\n", 1);
  _exit(127);
}

}  // namespace

void installStopHandlers() {
  struct sigaction sa {};
  sa.sa_handler = onStopSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: blocking calls return EINTR
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaction(sig, &sa, nullptr);
}

pid_t spawnProcess(const std::vector<std::string>& argv, const SpawnOptions& options) {
  if (argv.empty()) throw std::invalid_argument("spawnProcess: empty argv");
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(std::string("fork failed: ") + std::strerror(errno));
  if (pid == 0) execChild(argv, options, parent);
  // Also from the parent, so that a kill(-pid) right after the fork reaches the group.
  if (options.new_process_group) setpgid(pid, pid);
  return pid;
}

int exitStatusOf(int st) {
  if (WIFEXITED(st)) return WEXITSTATUS(st);
  if (WIFSIGNALED(st)) return 128 + WTERMSIG(st);
  return 1;
}

int runProcess(const std::vector<std::string>& argv, const SpawnOptions& options,
               double kill_grace_s, double timeout_s) {
  const pid_t pid = spawnProcess(argv, options);
  const auto t_start = std::chrono::steady_clock::now();
  bool term_sent = false;
  auto term_time = std::chrono::steady_clock::now();
  // Polling (20 ms) rather than a blocking wait: a stop signal arriving between a check and a
  // blocking waitpid would otherwise leave the child running.
  for (;;) {
    int st = 0;
    const pid_t r = waitpid(pid, &st, WNOHANG);
    if (r == pid) return exitStatusOf(st);
    if (r < 0 && errno != EINTR) return 1;
    const bool late = timeout_s > 0 && std::chrono::steady_clock::now() - t_start >
                                           std::chrono::duration<double>(timeout_s);
    if ((g_stop_signal || late) && !term_sent) {
      kill(pid, SIGTERM);
      term_sent = true;
      term_time = std::chrono::steady_clock::now();
    }
    if (term_sent && std::chrono::steady_clock::now() - term_time >
                         std::chrono::duration<double>(kill_grace_s)) {
      kill(pid, SIGKILL);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::string findInPath(const std::string& program) {
  if (program.find('/') != std::string::npos) {
    return access(program.c_str(), X_OK) == 0 ? program : "";
  }
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/bin:/bin";
  size_t start = 0;
  while (start <= dirs.size()) {
    const size_t end = dirs.find(':', start);
    const std::string d = dirs.substr(start, end == std::string::npos ? end : end - start);
    const std::string full = (d.empty() ? "." : d) + "/" + program;
    if (access(full.c_str(), X_OK) == 0 && std::filesystem::is_regular_file(full)) return full;
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return "";
}

std::string selfExecutable() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot resolve /proc/self/exe: " + ec.message());
  return p.string();
}

}  // namespace superodom::sweep
