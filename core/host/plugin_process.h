// Out-of-process plugin instances (deployment `"isolation": "process"`, and `plugin-check`).
//
// The plugin library runs unchanged in a child process (superodom-plugin-process, a small
// executable beside the CLI that runs runPluginProcess), connected to the host by one Unix
// socket. The host side (ProcessPluginInstance) forwards every ABI call (load, create, start,
// on_measurement, stop, destroy) as a frame and waits for its reply; the child forwards every
// host service the plugin calls (log, predict_state, preintegrate, submit_factor, health,
// get_extrinsic, publish_product) back, and the host answers them from its HostServices while
// the call is outstanding. Factors are validated in the child by the same code as in process
// (PluginInstance's trampolines), so the host receives exactly what it would have received.
//
// Determinism: a call returns only after its reply, and every service request the plugin made
// during the call precedes the reply on the socket and has been answered by then; a replay
// with isolation "process" therefore sees the same sequence of host-service calls as in process.
//
// Containment: when the child dies (a signal, exit(), a broken frame) or a call does not
// return within the call timeout (the child is then killed), the instance becomes dead:
// alive() is false, failure() names the cause, and every later call fails at once without
// blocking. restart() starts a new child with the same library and params.
//
// Frame: {uint32 type, uint32 reserved, uint64 length} then `length` payload bytes.
#pragma once

#include "core/host/plugin_host.h"

#include <sys/types.h>

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace superodom {

// The plugin's process died (a signal, exit()) or was killed after a call timeout, as opposed
// to the plugin reporting an error.
class PluginProcessDied : public PluginHostError {
 public:
  using PluginHostError::PluginHostError;
};

struct ProcessPluginOptions {
  // A call (create, start, on_measurement, stop) that has not returned after this long is a
  // hang: the child is killed and the instance is dead [s].
  double call_timeout_s = 30.0;
  // The child's start and the library's load (its static constructors) [s].
  double start_timeout_s = 30.0;
};

class ProcessPluginInstance : public PluginHandle {
 public:
  // Starts the child, loads the library there (the handshake) and creates the instance.
  // Throws PluginHostError with the plugin's message, or naming how the child died.
  ProcessPluginInstance(const std::filesystem::path& library, std::string name,
                        const std::string& params_json, HostServices* services,
                        const ProcessPluginOptions& options = {});
  ~ProcessPluginInstance() override;  // stop() if started, destroy, then the child ends
  // The handshake alone, in a child process: what the library's descriptor says. Throws
  // PluginHostError like PluginLibrary::load, or naming how the child died.
  static PluginInfo probe(const std::filesystem::path& library,
                          const ProcessPluginOptions& options = {});

  const std::string& name() const override { return name_; }
  const PluginInfo& info() const override { return info_; }
  void start() override;
  sod_status process(const sod_measurement& m, std::string* error) override;
  void stop() override;
  bool alive() const override;
  std::string failure() const override;
  // A new child with the same library, instance name and params: load, create, and start when
  // the instance had been started. Throws PluginHostError when that fails.
  void restart();
  pid_t pid() const { return pid_; }

  struct Link;  // the socket, its reader thread and the pending call (plugin_process.cpp)

 private:
  ProcessPluginInstance(const std::filesystem::path& library, const ProcessPluginOptions& options);
  void launch();    // the child and the handshake
  void create();    // the instance in the child
  void shutdown();  // destroy (when alive), then reap the child
  std::filesystem::path library_;
  std::string name_, params_;
  HostServices* services_;
  struct NoServices : HostServices {  // the probe creates no instance, so nobody asks
    sod_status submitFactor(const std::string&, const sod_factor&) override {
      return SOD_UNAVAILABLE;
    }
  } probe_services_;
  ProcessPluginOptions options_;
  PluginInfo info_;
  pid_t pid_ = -1;
  std::unique_ptr<Link> link_;
  bool started_ = false;
};

// The child executable, superodom-plugin-process (core/host/plugin_process_main.cpp), found by
// pluginProcessExecutable(): $SUPERODOM_PLUGIN_PROCESS, else beside the running program or the
// module holding the host code (the CLI, the embedding library or a test program), or in ../bin
// relative to either. Throws PluginHostError listing the places looked at.
constexpr const char* kPluginProcessExecutable = "superodom-plugin-process";
std::filesystem::path pluginProcessExecutable();

// The child's body: serves the host on socket `fd` until the host closes it or sends destroy.
// Returns the process's exit status.
int runPluginProcess(int fd);

}  // namespace superodom
