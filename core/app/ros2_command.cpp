// `superodom ros2 DEPLOYMENT`: the live ROS 2 node over Cyclone DDS (core/ros2live/ros2_node.h).
#include <CLI/CLI.hpp>

#include <iostream>

#include "core/app/commands.h"
#include "core/ros2live/ros2_node.h"

namespace superodom::app {

void registerRos2(CLI::App& app, int* exit_code) {
  auto* cmd = app.add_subcommand("ros2",
                                 "Run a deployment live on ROS 2 (source.type \"ros2\") through "
                                 "Cyclone DDS: subscribe, fuse, publish");
  static ros2live::Ros2NodeOptions opt;
  cmd->add_option("CONFIG", opt.config, "Deployment JSON file with source.type \"ros2\"")
      ->required();
  cmd->add_option("--out", opt.out_dir,
                  "Output directory written at SIGINT/SIGTERM (overrides output.directory)");
  cmd->add_flag("--no-output", opt.no_output, "Write no output files at shutdown");
  cmd->add_option("--mode", opt.mode, "realtime (default) or replay (every push to completion)")
      ->check(CLI::IsMember({"replay", "realtime"}));
  cmd->add_flag("--wait-for-plugins", opt.wait_for_plugins,
                "Each IMU sample waits for the plugins (latency includes their processing)");
  cmd->add_option("--domain-id", opt.domain_id,
                  "DDS domain (ROS_DOMAIN_ID); default: source.domain_id, else ROS_DOMAIN_ID, "
                  "else 0")
      ->check(CLI::Range(0, 232));
  cmd->add_flag("--verbose", opt.verbose, "Also print the plugins' info and debug logs");
  cmd->callback([exit_code] {
    try {
      *exit_code = ros2live::runRos2Node(opt, std::cout, std::cerr);
    } catch (const std::exception& e) {
      std::cerr << "superodom ros2: error: " << e.what() << "\n";
      *exit_code = 1;
    }
  });
}

}  // namespace superodom::app
