// Subcommands of the superodom CLI. Each registers itself on the CLI11 app and stores its exit
// code for main() to return.
#pragma once

#include <string>

namespace CLI {
class App;
}

namespace superodom::app {

void registerCommands(CLI::App& app);
// `superodom ros` (ros_command.cpp), when built with SUPERODOM_BUILD_ROS1.
void registerRos(CLI::App& app, int* exit_code);
// `superodom ros2` (ros2_command.cpp), when built with SUPERODOM_BUILD_DDS.
void registerRos2(CLI::App& app, int* exit_code);
int exitCode();
std::string abiVersionString();

}  // namespace superodom::app
