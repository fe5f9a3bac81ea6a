// Naming the plugin that brings the process down (in-process plugins).
//
// The host marks every call into a plugin (load, create, start, on_measurement, stop, destroy)
// with a PluginCallScope. A fatal signal (SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL) then prints,
// before the process dies with that signal, which plugin instance and library was executing
// which call on the crashing thread (or, when the crashing thread was in none, whose library
// code it was executing, or which calls were active elsewhere). An exit() called from inside a
// plugin call prints the same and makes the exit status non-zero.
//
// Everything the signal handler reads is set up beforehand and read with atomics; the handler
// formats with its own integer code and writes with write(2), then re-raises the signal.
#pragma once

#include <superodom/plugin_abi.h>

#include <string>

namespace superodom {

// What a plugin call is; every pointer stays valid for the duration of the scope.
struct PluginCall {
  const char* instance = "";  // instance name ("" while loading the library)
  const char* library = "";   // library path
  const char* call = "";      // "on_measurement", "create", ...
  const char* sensor = nullptr;  // on_measurement: the measurement's sensor
  sod_time_ns t = 0;             // on_measurement: its stamp [ns]
};

// Marks the calling thread as executing `call` until destruction. Nests (the previous call of
// the thread is restored). Cheap: two atomic stores.
class PluginCallScope {
 public:
  explicit PluginCallScope(const PluginCall* call);
  ~PluginCallScope();
  PluginCallScope(const PluginCallScope&) = delete;
  PluginCallScope& operator=(const PluginCallScope&) = delete;

 private:
  int slot_;
  const PluginCall* previous_;
};

// Installs the fatal-signal handlers and the exit() check once per process (idempotent).
// `program` prefixes the message ("superodom").
void installPluginCrashReport(const char* program);

// Remembers the address range of a loaded library so that a crash on a thread that is in no
// plugin call (a plugin's own thread) can still be attributed. `path` as loaded.
void registerPluginLibraryCode(const std::string& path);

// "plugin 'x' (lib): on_measurement (sensor 'imu', t=1.234 s)" for the calling thread's
// current call, or "" when it is in none.
std::string describeCurrentPluginCall();

}  // namespace superodom
