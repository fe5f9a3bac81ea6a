// superodom: the command-line front end. Every subcommand prints one clear line on error and
// exits non-zero.
#include "core/app/commands.h"
#include "core/host/plugin_guard.h"
#include "core/io/atomic_file.h"
#include "core/io/output_set.h"

#include <CLI/CLI.hpp>

#include <signal.h>

#include <csignal>
#include <iostream>

namespace {

// A command ended by SIGINT, SIGTERM or SIGHUP removes its temporary files (a bag being
// simulated, a plot) and unpublished output sets before it dies of the signal. Commands that stop
// gracefully (run, ros, sweep) install their own handlers while they run.
void removeTemporariesAndEnd(int sig) {
  superodom::removeUncommittedTempFiles();
  superodom::discardUnpublishedOutputSets();
  ::signal(sig, SIG_DFL);
  ::raise(sig);  // blocked in this handler: delivered, with the default action, when it returns
}

// A signal the parent ignores (nohup's SIGHUP, SIGINT of a background job of sh) stays ignored.
void installTemporaryCleanup() {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction old {};
    if (::sigaction(sig, nullptr, &old) != 0 || old.sa_handler == SIG_IGN) continue;
    struct sigaction sa {};
    sa.sa_handler = removeTemporariesAndEnd;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    ::sigaction(sig, &sa, nullptr);
  }
}

}  // namespace

int main(int argc, char** argv) {
  installTemporaryCleanup();
  // A plugin that crashes or calls exit() is named before the process ends.
  superodom::installPluginCrashReport("superodom");
  // A file growing past the size limit (ulimit -f) fails its write with EFBIG, reported as one
  // error naming the file, instead of the default SIGXFSZ killing the process.
  std::signal(SIGXFSZ, SIG_IGN);
  CLI::App app{"superodom " SUPERODOM_VERSION
               " - IMU-centric multi-sensor odometry (Super Odometry) with run-time plugins"};
  app.set_version_flag("--version", std::string("superodom ") + SUPERODOM_VERSION +
                                        " (plugin ABI " + superodom::app::abiVersionString() + ")");
  app.require_subcommand(1);
  superodom::app::registerCommands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return superodom::app::exitCode();
}
