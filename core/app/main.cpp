// superodom: the command-line front end. Every subcommand prints one clear line on error and
// exits non-zero.
#include "core/app/commands.h"
#include "core/host/plugin_guard.h"

#include <CLI/CLI.hpp>

#include <csignal>
#include <iostream>

int main(int argc, char** argv) {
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
