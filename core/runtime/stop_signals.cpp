#include "core/runtime/stop_signals.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>

#include "core/io/atomic_file.h"
#include "core/io/output_set.h"

namespace superodom {
namespace {

std::atomic<int> g_signal{0};
std::atomic<int> g_pipe_write{-1};
int g_pipe_read = -1;
bool g_installed = false;
struct sigaction g_previous_int, g_previous_term;

void onStopSignal(int sig) {
  const int saved_errno = errno;
  int expected = 0;
  if (!g_signal.compare_exchange_strong(expected, sig)) {
    // The second signal: stop now. The signal stays blocked until this handler returns, and is
    // then delivered with the default action.
    discardUnpublishedOutputSets();
    removeUncommittedTempFiles();
    ::signal(sig, SIG_DFL);
    ::raise(sig);
    errno = saved_errno;
    return;
  }
  const int fd = g_pipe_write.load();
  if (fd >= 0) {
    const char byte = 1;
    [[maybe_unused]] const ssize_t n = ::write(fd, &byte, 1);
  }
  errno = saved_errno;
}

}  // namespace

StopSignals::StopSignals() {
  if (g_installed) throw std::logic_error("StopSignals: one instance at a time");
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0)
    throw std::runtime_error(std::string("cannot create the stop pipe: ") + std::strerror(errno));
  g_pipe_read = fds[0];
  g_pipe_write = fds[1];
  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = onStopSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;  // the loop polls; reads and writes elsewhere need not see EINTR
  sigaction(SIGINT, &sa, &g_previous_int);
  sigaction(SIGTERM, &sa, &g_previous_term);
  g_installed = true;
}

StopSignals::~StopSignals() {
  sigaction(SIGINT, &g_previous_int, nullptr);
  sigaction(SIGTERM, &g_previous_term, nullptr);
  const int w = g_pipe_write.exchange(-1);
  if (w >= 0) ::close(w);
  if (g_pipe_read >= 0) ::close(g_pipe_read);
  g_pipe_read = -1;
  g_installed = false;
}

int StopSignals::signal() const { return g_signal.load(); }

bool StopSignals::sleepUntil(std::chrono::steady_clock::time_point deadline) const {
  while (!requested()) {
    const auto left = deadline - std::chrono::steady_clock::now();
    if (left <= std::chrono::steady_clock::duration::zero()) return true;
    const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
    struct timespec ts;
    ts.tv_sec = static_cast<time_t>(ns / 1000000000);
    ts.tv_nsec = static_cast<long>(ns % 1000000000);
    struct pollfd p {
      g_pipe_read, POLLIN, 0
    };
    ::ppoll(&p, 1, &ts, nullptr);
  }
  return false;
}

const char* signalName(int sig) {
  switch (sig) {
    case SIGINT:
      return "SIGINT";
    case SIGTERM:
      return "SIGTERM";
    default:
      return "signal";
  }
}

}  // namespace superodom
