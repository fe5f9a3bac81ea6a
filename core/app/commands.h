// Subcommands of the superodom CLI. Each registers itself on the CLI11 app and stores its exit
// code for main() to return.
#pragma once

#include <string>

namespace CLI {
class App;
}

namespace superodom::app {

void registerCommands(CLI::App& app);
int exitCode();
std::string abiVersionString();

}  // namespace superodom::app
