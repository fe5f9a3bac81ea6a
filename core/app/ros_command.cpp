// `superodom ros DEPLOYMENT`: the live ROS 1 node (core/ros1/ros_node.h).
#include <CLI/CLI.hpp>

#include <iostream>

#include "core/app/commands.h"
#include "core/ros1/ros_node.h"

namespace superodom::app {

void registerRos(CLI::App& app, int* exit_code) {
  auto* cmd = app.add_subcommand(
      "ros", "Run a deployment live on ROS 1 (source.type \"ros\"): subscribe, fuse, publish");
  static ros1::RosNodeOptions opt;
  cmd->add_option("CONFIG", opt.config, "Deployment JSON file with source.type \"ros\"")
      ->required();
  cmd->add_option("--out", opt.out_dir,
                  "Output directory written at SIGINT/SIGTERM (overrides output.directory)");
  cmd->add_flag("--no-output", opt.no_output, "Write no output files at shutdown");
  cmd->add_option("--mode", opt.mode, "realtime (default) or replay (every push to completion)")
      ->check(CLI::IsMember({"replay", "realtime"}));
  cmd->add_flag("--wait-for-plugins", opt.wait_for_plugins,
                "Each IMU sample waits for the plugins and the solve on the IMU thread "
                "(latency includes the plugins' processing and the solve)");
  cmd->add_option("--master-timeout", opt.master_timeout_s,
                  "Seconds to wait for the ROS master (default: source.master_timeout_s)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--node-name", opt.node_name, "ROS node name")->default_val("superodom");
  cmd->add_flag("--verbose", opt.verbose, "Also print the plugins' info and debug logs");
  cmd->callback([exit_code] {
    try {
      *exit_code = ros1::runRosNode(opt, std::cout, std::cerr);
    } catch (const std::exception& e) {
      std::cerr << "superodom ros: error: " << e.what() << "\n";
      *exit_code = 1;
    }
  });
}

}  // namespace superodom::app
