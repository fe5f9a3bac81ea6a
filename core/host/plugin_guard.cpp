#include "core/host/plugin_guard.h"

#include <dlfcn.h>
#include <link.h>
#include <signal.h>
#include <sys/syscall.h>
#include <ucontext.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>

namespace superodom {
namespace {

// --- which thread is in which plugin call ---------------------------------------------------

// One slot per thread that has called into a plugin; a thread claims a free slot on its first
// call and frees it when it exits. 256 threads in plugin calls at once is far beyond any
// deployment; a thread that finds no slot is simply not tracked.
constexpr int kSlots = 256;
struct Slot {
  std::atomic<long> tid{0};
  std::atomic<const PluginCall*> call{nullptr};
};
Slot g_slots[kSlots];

std::atomic<long> g_exiting_tid{0};
std::atomic<const PluginCall*> g_exiting_call{nullptr};

long currentTid() { return static_cast<long>(syscall(SYS_gettid)); }

// The calling thread's slot, with an alternate signal stack so that a stack overflow inside a
// plugin still reaches the handler; both released when the thread ends.
struct ThreadSlot {
  int index = -1;
  void* alt_stack = nullptr;
  bool tried = false;
  ~ThreadSlot() {
    if (alt_stack) {
      stack_t ss{};
      ss.ss_flags = SS_DISABLE;
      sigaltstack(&ss, nullptr);
      std::free(alt_stack);
    }
    if (index >= 0) {
      // exit() runs the thread-local destructors before the atexit handlers: a thread that
      // ends inside a plugin call leaves the call for onExit() to name.
      if (const PluginCall* c = g_slots[index].call.load()) {
        g_exiting_tid.store(g_slots[index].tid.load());
        g_exiting_call.store(c);
      }
      g_slots[index].call.store(nullptr);
      g_slots[index].tid.store(0);
    }
  }
  int get() {
    if (tried) return index;
    tried = true;
    const long tid = currentTid();
    for (int i = 0; i < kSlots; ++i) {
      long expected = 0;
      if (g_slots[i].tid.compare_exchange_strong(expected, tid)) {
        index = i;
        break;
      }
    }
    stack_t old{};
    if (sigaltstack(nullptr, &old) == 0 && (old.ss_flags & SS_DISABLE)) {
      constexpr size_t kAltStack = 64 * 1024;
      alt_stack = std::malloc(kAltStack);
      if (alt_stack) {
        stack_t ss{};
        ss.ss_sp = alt_stack;
        ss.ss_size = kAltStack;
        if (sigaltstack(&ss, nullptr) != 0) {
          std::free(alt_stack);
          alt_stack = nullptr;
        }
      }
    }
    return index;
  }
};
thread_local ThreadSlot t_slot;

// --- address ranges of loaded plugin libraries ------------------------------------------------

constexpr int kLibraries = 64;
constexpr size_t kPathBytes = 512;
struct CodeRange {
  std::atomic<uintptr_t> lo{0}, hi{0};
  char path[kPathBytes] = {0};
};
CodeRange g_code[kLibraries];
std::mutex g_code_mu;

// --- formatting without allocation (usable in the signal handler) ---------------------------

struct Text {
  char buf[2048];
  size_t n = 0;
  void add(const char* s) {
    while (s && *s && n + 1 < sizeof(buf)) buf[n++] = *s++;
  }
  void addInt(unsigned long long v, int min_digits = 1) {
    char d[24];
    int k = 0;
    do {
      d[k++] = static_cast<char>('0' + v % 10);
      v /= 10;
    } while (v && k < 24);
    while (k < min_digits && k < 24) d[k++] = '0';
    while (k > 0 && n + 1 < sizeof(buf)) buf[n++] = d[--k];
  }
  void addHex(uintptr_t v) {
    add("0x");
    char d[20];
    int k = 0;
    do {
      d[k++] = "0123456789abcdef"[v & 15];
      v >>= 4;
    } while (v && k < 20);
    while (k > 0 && n + 1 < sizeof(buf)) buf[n++] = d[--k];
  }
  // t [ns] as seconds with nine decimals.
  void addTime(sod_time_ns t) {
    if (t < 0) {
      add("-");
      t = -t;
    }
    addInt(static_cast<unsigned long long>(t / 1000000000));
    add(".");
    addInt(static_cast<unsigned long long>(t % 1000000000), 9);
  }
  void describe(const PluginCall& c) {
    if (c.instance && *c.instance) {
      add("plugin '");
      add(c.instance);
      add("' (library ");
      add(c.library);
      add(")");
    } else {
      add("plugin library ");
      add(c.library);
    }
    add(" in ");
    add(c.call);
    if (c.sensor) {
      add(" (sensor '");
      add(c.sensor);
      add("', t=");
      addTime(c.t);
      add(" s)");
    }
  }
  void write(int fd) const {
    size_t off = 0;
    while (off < n) {
      const ssize_t w = ::write(fd, buf + off, n - off);
      if (w <= 0) return;
      off += static_cast<size_t>(w);
    }
  }
};

const char* g_program = "superodom";
std::atomic<bool> g_installed{false};

const char* signalName(int sig) {
  switch (sig) {
    case SIGSEGV:
      return "SIGSEGV (segmentation fault)";
    case SIGABRT:
      return "SIGABRT (abort)";
    case SIGBUS:
      return "SIGBUS (bus error)";
    case SIGFPE:
      return "SIGFPE (arithmetic exception)";
    case SIGILL:
      return "SIGILL (illegal instruction)";
    default:
      return "fatal signal";
  }
}

const PluginCall* callOf(long tid) {
  for (auto& s : g_slots)
    if (s.tid.load(std::memory_order_acquire) == tid) return s.call.load(std::memory_order_acquire);
  return nullptr;
}

uintptr_t faultingPc(void* uctx) {
#if defined(__x86_64__)
  return uctx ? static_cast<uintptr_t>(static_cast<ucontext_t*>(uctx)->uc_mcontext.gregs[REG_RIP])
              : 0;
#elif defined(__aarch64__)
  return uctx ? static_cast<uintptr_t>(static_cast<ucontext_t*>(uctx)->uc_mcontext.pc) : 0;
#else
  (void)uctx;
  return 0;
#endif
}

void onFatalSignal(int sig, siginfo_t* info, void* uctx) {
  Text m;
  m.add(g_program);
  m.add(": fatal signal ");
  m.add(signalName(sig));
  if ((sig == SIGSEGV || sig == SIGBUS) && info) {
    m.add(" at address ");
    m.addHex(reinterpret_cast<uintptr_t>(info->si_addr));
  }
  if (const PluginCall* c = callOf(currentTid())) {
    m.add(" in ");
    m.describe(*c);
  } else {
    const uintptr_t pc = faultingPc(uctx);
    const char* owner = nullptr;
    for (int i = kLibraries - 1; i >= 0 && pc; --i)
      if (pc >= g_code[i].lo.load() && pc < g_code[i].hi.load()) owner = g_code[i].path;
    if (owner) {
      m.add(" in the code of plugin library ");
      m.add(owner);
      m.add(" (on a thread outside any host call into a plugin)");
    } else {
      bool any = false;
      for (auto& s : g_slots) {
        const PluginCall* c = s.call.load(std::memory_order_acquire);
        if (!c) continue;
        m.add(any ? "; " : " (not inside a plugin call; active on other threads: ");
        m.describe(*c);
        any = true;
      }
      m.add(any ? ")" : " (not inside a plugin call)");
    }
  }
  m.add("\n");
  m.write(STDERR_FILENO);
  // Die of the same signal, so that the exit status and a core dump stay what they would be.
  signal(sig, SIG_DFL);
  raise(sig);
}

void onExit() {
  const long tid = currentTid();
  const PluginCall* c = callOf(tid);
  if (!c && g_exiting_tid.load() == tid) c = g_exiting_call.load();
  if (!c) return;
  Text m;
  m.add(g_program);
  m.add(": ");
  m.describe(*c);
  m.add(" called exit(): the process ends without finishing its work (exit status 1)\n");
  std::fflush(nullptr);
  m.write(STDERR_FILENO);
  _exit(1);
}

}  // namespace

PluginCallScope::PluginCallScope(const PluginCall* call) : slot_(t_slot.get()) {
  previous_ = slot_ >= 0 ? g_slots[slot_].call.exchange(call, std::memory_order_acq_rel) : nullptr;
}

PluginCallScope::~PluginCallScope() {
  if (slot_ >= 0) g_slots[slot_].call.store(previous_, std::memory_order_release);
}

void installPluginCrashReport(const char* program) {
  if (g_installed.exchange(true)) return;
  if (program) g_program = program;
  // The main thread's alternate stack (other threads get theirs on their first plugin call).
  t_slot.get();
  struct sigaction sa{};
  sa.sa_sigaction = &onFatalSignal;
  sa.sa_flags = SA_SIGINFO | SA_ONSTACK | SA_RESETHAND | SA_NODEFER;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL}) sigaction(sig, &sa, nullptr);
  std::atexit(&onExit);
}

void registerPluginLibraryCode(const std::string& path) {
  struct Search {
    const std::string* path;
    uintptr_t lo = UINTPTR_MAX, hi = 0;
  } search{&path};
  // The library's executable segments, found by its (canonical) file name among the loaded
  // objects.
  char* real = realpath(path.c_str(), nullptr);
  const std::string want = real ? real : path;
  std::free(real);
  search.path = &want;
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* data) -> int {
        auto* s = static_cast<Search*>(data);
        if (!info->dlpi_name || !*info->dlpi_name) return 0;
        char* r = realpath(info->dlpi_name, nullptr);
        const bool same = r && *s->path == r;
        std::free(r);
        if (!same) return 0;
        for (int i = 0; i < info->dlpi_phnum; ++i) {
          const ElfW(Phdr)& ph = info->dlpi_phdr[i];
          if (ph.p_type != PT_LOAD || !(ph.p_flags & PF_X)) continue;
          const uintptr_t lo = info->dlpi_addr + ph.p_vaddr;
          s->lo = std::min(s->lo, lo);
          s->hi = std::max(s->hi, lo + ph.p_memsz);
        }
        return 1;
      },
      &search);
  if (search.hi <= search.lo) return;
  std::lock_guard<std::mutex> lk(g_code_mu);
  // Reuse the slot of the same range (a library loaded again) or take a free one; when all are
  // taken, the oldest entry is overwritten.
  int target = -1;
  for (int i = 0; i < kLibraries && target < 0; ++i)
    if (g_code[i].lo.load() == search.lo || g_code[i].hi.load() == 0) target = i;
  if (target < 0) {
    for (int i = 1; i < kLibraries; ++i) {
      g_code[i - 1].lo.store(g_code[i].lo.load());
      g_code[i - 1].hi.store(g_code[i].hi.load());
      std::memcpy(g_code[i - 1].path, g_code[i].path, kPathBytes);
    }
    target = kLibraries - 1;
  }
  g_code[target].hi.store(0);
  std::snprintf(g_code[target].path, kPathBytes, "%s", path.c_str());
  g_code[target].lo.store(search.lo);
  g_code[target].hi.store(search.hi);
}

std::string describeCurrentPluginCall() {
  const int slot = t_slot.get();
  const PluginCall* c = slot >= 0 ? g_slots[slot].call.load() : nullptr;
  if (!c) return std::string();
  Text m;
  m.describe(*c);
  return std::string(m.buf, m.n);
}

}  // namespace superodom
