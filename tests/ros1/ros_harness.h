// Test harness for the live node: a private ROS master on a free loopback port, processes
// started in their own process groups (killed with the group when the harness goes, and with
// the test process itself through PR_SET_PDEATHSIG), ROS_HOME and ROS_LOG_DIR in a temporary
// directory. Nothing listens beyond 127.0.0.1 and the default port 11311 is never used.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace superodom::test {

namespace fs = std::filesystem;

// A TCP port on 127.0.0.1 that nothing listens on right now (the kernel's choice), never 11311.
inline int freeLoopbackPort() {
  for (int attempt = 0; attempt < 20; ++attempt) {
    const int s = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    socklen_t len = sizeof(a);
    int port = -1;
    if (bind(s, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0 &&
        getsockname(s, reinterpret_cast<sockaddr*>(&a), &len) == 0)
      port = ntohs(a.sin_port);
    close(s);
    if (port > 0 && port != 11311) return port;
  }
  throw std::runtime_error("no free loopback port");
}

inline bool portAccepts(int port) {
  const int s = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<uint16_t>(port));
  const bool ok = connect(s, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
  close(s);
  return ok;
}

inline std::string readText(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// One child process running `sh -c command` with stdout+stderr into `log`.
class Process {
 public:
  Process(const std::string& command, const fs::path& log) : log_(log) {
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      setpgid(0, 0);
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      FILE* f = std::fopen(log.c_str(), "w");
      if (f) {
        dup2(fileno(f), 1);
        dup2(fileno(f), 2);
      }
      // exec env: the command (with its leading VAR=value words) replaces the shell, so a
      // signal reaches it and its exit status is the process's own.
      execl("/bin/sh", "sh", "-c", ("exec env " + command).c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    setpgid(pid_, pid_);
  }
  ~Process() { kill(SIGKILL); }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  pid_t pid() const { return pid_; }
  bool running() {
    poll();
    return !done_;
  }
  // Signals the process group.
  void kill(int sig) {
    if (done_ || pid_ <= 0) return;
    ::kill(-pid_, sig);
    if (sig == SIGKILL) wait(10.0);
  }
  // Waits up to timeout_s; returns the exit code (128 + signal when killed) or -1 on timeout.
  int wait(double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (!done_) {
      poll();
      if (done_) break;
      if (std::chrono::steady_clock::now() > end) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return code_;
  }
  std::string output() const { return readText(log_); }
  const fs::path& logPath() const { return log_; }

 private:
  void poll() {
    if (done_) return;
    int st = 0;
    if (waitpid(pid_, &st, WNOHANG) == pid_) {
      done_ = true;
      code_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    }
  }
  fs::path log_;
  pid_t pid_ = -1;
  bool done_ = false;
  int code_ = -1;
};

// A private ROS world: temp dir, environment, master.
class RosWorld {
 public:
  explicit RosWorld(const std::string& name, bool start_master = true) {
    dir_ = fs::temp_directory_path() / ("superodom_ros1_" + name + "_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "ros_home");
    fs::create_directories(dir_ / "log");
    port_ = freeLoopbackPort();
    env_ = "ROS_MASTER_URI=http://127.0.0.1:" + std::to_string(port_) +
           " ROS_IP=127.0.0.1 ROS_HOSTNAME=127.0.0.1 ROS_HOME=" + (dir_ / "ros_home").string() +
           " ROS_LOG_DIR=" + (dir_ / "log").string() + " PYTHONUNBUFFERED=1 ";
    if (start_master) {
      master_ = start("rosmaster --core -p " + std::to_string(port_) + " -w 2", "master");
      const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(30);
      while (!portAccepts(port_)) {
        if (!master_->running() || std::chrono::steady_clock::now() > end)
          throw std::runtime_error("rosmaster did not start: " + master_->output());
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    }
  }
  ~RosWorld() {
    // Everything started here stops here, master last.
    for (auto it = procs_.rbegin(); it != procs_.rend(); ++it) (*it)->kill(SIGKILL);
    procs_.clear();
    if (master_) master_->kill(SIGKILL);
    if (!keep_) fs::remove_all(dir_);
  }
  // Starts `command` with the world's environment; the log is <dir>/<name>.log.
  std::shared_ptr<Process> start(const std::string& command, const std::string& name) {
    auto p = std::make_shared<Process>(env_ + command, dir_ / (name + ".log"));
    if (name != "master") procs_.push_back(p);
    return p;
  }
  // Runs to completion (up to timeout_s); returns the exit code and the output.
  std::pair<int, std::string> run(const std::string& command, const std::string& name,
                                  double timeout_s = 600) {
    auto p = start(command, name);
    const int rc = p->wait(timeout_s);
    return {rc, p->output()};
  }
  const fs::path& dir() const { return dir_; }
  int port() const { return port_; }
  const std::string& env() const { return env_; }
  void keep() { keep_ = true; }  // leave the directory for inspection (on failure)

 private:
  fs::path dir_;
  int port_ = 0;
  std::string env_;
  std::shared_ptr<Process> master_;
  std::vector<std::shared_ptr<Process>> procs_;
  bool keep_ = false;
};

// Polls `pred` every 50 ms up to timeout_s.
template <class Pred>
bool waitFor(Pred pred, double timeout_s) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return pred();
}

}  // namespace superodom::test
