#include "core/app/commands.h"

#include "core/config/deployment.h"
#include "core/config/deployment_io.h"
#include "core/config/text_file.h"
#include "core/eval/eval_command.h"
#include "core/host/plugin_check.h"
#include "core/host/plugin_host.h"
#include "core/runtime/pipeline.h"
#include "core/runtime/run.h"
#include "core/sim/simulator.h"
#include "core/sweep/sweep_command.h"

#include <CLI/CLI.hpp>

#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

namespace superodom::app {
namespace {

int g_exit_code = 0;

// Runs a subcommand body; any exception becomes one line on stderr and exit status 1.
template <class F>
void guarded(const char* command, F&& body) {
  try {
    g_exit_code = body();
  } catch (const std::exception& e) {
    std::cerr << "superodom " << command << ": error: " << e.what() << "\n";
    g_exit_code = 1;
  }
}

std::string readParamsArgument(const std::string& arg) {
  if (arg.empty() || arg[0] != '@') return arg;
  return readConfigFile(arg.substr(1), "params file");
}

void registerPlugins(CLI::App& app) {
  auto* cmd = app.add_subcommand("plugins", "List every plugin found in the search path");
  static std::vector<std::string> extra;
  cmd->add_option("--plugin-path", extra, "Extra directories to search (before the defaults)");
  cmd->callback([] {
    guarded("plugins", [] {
      const auto files = discoverPlugins(extra);
      std::cout << std::left << std::setw(18) << "ID" << std::setw(10) << "VERSION" << std::setw(6)
                << "ABI" << std::setw(28) << "INPUTS" << std::setw(40) << "OUTPUTS"
                << "PATH\n";
      int bad = 0;
      for (const auto& f : files) {
        try {
          auto lib = PluginLibrary::load(f);
          const auto& d = lib->descriptor();
          std::cout << std::left << std::setw(18) << d.id << std::setw(10)
                    << (d.version ? d.version : "?") << std::setw(6) << lib->abiVersion()
                    << std::setw(28) << measurementKindNames(d.consumes) << std::setw(40)
                    << factorKindNames(d.emits) << f.string() << "\n";
        } catch (const std::exception& e) {
          ++bad;
          std::cerr << "skipped: " << e.what() << "\n";
        }
      }
      std::cerr << files.size() - bad << " plugin(s) found; search path:";
      for (const auto& d : pluginSearchPath(extra)) std::cerr << " " << d.string();
      std::cerr << "\n";
      return 0;
    });
  });
}

void registerValidate(CLI::App& app) {
  auto* cmd = app.add_subcommand("validate", "Validate a deployment file and its plugins");
  static std::string config;
  static bool print = false;
  cmd->add_option("CONFIG", config, "Deployment JSON file")->required();
  cmd->add_flag("--print", print,
                "Print the resolved deployment (defaults filled, ${VAR} substituted)");
  cmd->callback([] {
    guarded("validate", [] {
      const Deployment d = loadDeployment(config);
      if (print) std::cout << deploymentToJson(d) << "\n";
      checkSourceExists(d);
      // Each enabled plugin is loaded and created with its params exactly as `run` does (the
      // pipeline's own construction), so params that `run` would reject fail here too. The
      // instances are destroyed without being started.
      PipelineOptions popt;
      popt.log = [](const std::string& line) { std::cerr << line << "\n"; };
      const Pipeline pipeline(d, popt);
      for (const PluginProvenance& p : pipeline.provenance())
        std::cout << "plugin " << p.name << ": " << p.id << " " << p.version << " (ABI " << p.abi
                  << ") " << p.path << "\n";
      std::cout << config << ": valid (" << d.plugins.size() << " plugin(s), source "
                << d.source.type << " " << d.source.path << ")\n";
      return 0;
    });
  });
}

void registerPluginCheck(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "plugin-check", "Check a plugin's conformance to the ABI (handshake, lifecycle, factors)");
  static PluginCheckOptions opt;
  static std::string params;
  cmd->add_option("LIB", opt.library, "Plugin id, file name or path")->required();
  cmd->add_option("--params", params, "Params JSON text, or @file")->default_val("{}");
  cmd->add_option("--duration", opt.duration_s, "Synthetic input duration [s]")
      ->default_val(4.0)
      ->check(CLI::Range(0.5, 600.0));
  cmd->add_option("--plugin-path", opt.plugin_paths, "Extra plugin directories");
  cmd->add_flag("--in-process", opt.in_process,
                "Run the plugin in this process (default: a child process, so that a crash or a "
                "hang is reported)");
  cmd->add_option("--call-timeout", opt.call_timeout_s,
                  "A plugin call that has not returned after this many seconds is a hang")
      ->default_val(5.0)
      ->check(CLI::Range(0.01, 3600.0));
  cmd->add_option("--time-limit", opt.time_limit_s,
                  "Wall seconds per run before the plugin is too slow (0: max(60, 10 x duration))")
      ->default_val(0.0)
      ->check(CLI::NonNegativeNumber);
  cmd->callback([] {
    guarded("plugin-check", [] {
      opt.params = readParamsArgument(params);
      const PluginCheckResult r = runPluginCheck(opt);
      printPluginCheck(r, std::cout);
      return r.passed() ? 0 : 1;
    });
  });
}

void registerRun(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Run a deployment over its input and write the outputs");
  static RunOptions opt;
  cmd->add_option("CONFIG", opt.config, "Deployment JSON file")->required();
  cmd->add_option("--input", opt.input, "Override the deployment's source path");
  cmd->add_option("--out", opt.out_dir, "Output directory (overrides output.directory)");
  cmd->add_option("--mode", opt.mode, "replay (deterministic) or realtime")
      ->check(CLI::IsMember({"replay", "realtime"}));
  cmd->add_option("--rate", opt.rate,
                  "realtime mode: input seconds per wall second (0 = as fast as possible)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--quiet", opt.quiet, "No progress line");
  cmd->add_flag("--verbose", opt.verbose, "Also print the plugins' info and debug logs");
  cmd->callback([] { guarded("run", [] { return runDeployment(opt, std::cout, std::cerr); }); });
}

void registerEval(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "eval", "Evaluate an estimated trajectory against ground truth (ATE, RPE)");
  static EvalOptions opt;
  cmd->add_option("--est", opt.est,
                  "Estimated trajectory: a file, BAG:TOPIC (PoseStamped, "
                  "PoseWithCovarianceStamped, Odometry) or BAG:/tf:PARENT.CHILD")
      ->required();
  cmd->add_option("--gt", opt.gt, "Ground-truth trajectory (as --est)")->required();
  cmd->add_option("--format", opt.format, "Trajectory files: tum | kitti | euroc")
      ->check(CLI::IsMember({"tum", "kitti", "euroc"}));
  cmd->add_option("--align", opt.align, "se3 | sim3 | posyaw | none")
      ->check(CLI::IsMember({"se3", "sim3", "posyaw", "none"}));
  cmd->add_option("--rpe-delta", opt.rpe_delta, "RPE step (evo_rpe -d)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--rpe-unit", opt.rpe_unit, "m (path length) | f (frames) (evo_rpe -u)")
      ->check(CLI::IsMember({"m", "f", "frames"}));
  cmd->add_flag("--all-pairs", opt.rpe_all_pairs,
                "RPE over every pair at the step, not consecutive pairs (evo_rpe --all_pairs)");
  cmd->add_flag("--pairs-from-reference", opt.rpe_pairs_from_reference,
                "Path lengths of the ground truth, not of the aligned estimate "
                "(evo_rpe --pairs_from_reference)");
  cmd->add_option("--rpe-delta-tol", opt.rpe_delta_tol,
                  "All pairs in metres: accepted |path - step| as a fraction of the step "
                  "(evo_rpe -t)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-time-diff", opt.max_time_diff, "Association tolerance [s]");
  cmd->add_option("--gt-times", opt.gt_times, "KITTI times file");
  cmd->add_flag("--json", opt.json, "JSON output");
  cmd->add_flag("--horizontal", opt.horizontal,
                "Errors in the x-y plane only (for a GNSS reference with unusable altitude)");
  cmd->add_option("--plot", opt.plot, "Write a plot (FILE.png or FILE.svg)");
  cmd->callback([] { guarded("eval", [] { return runEval(opt, std::cout, std::cerr); }); });
}

void registerGnssTrack(CLI::App& app) {
  auto* cmd = app.add_subcommand("gnss-track",
                                 "Convert a bag's NavSatFix topic into a TUM track in local ENU");
  static std::string bag, topic = "/fix", out;
  cmd->add_option("BAG", bag, "ROS1 bag")->required();
  cmd->add_option("--topic", topic, "sensor_msgs/NavSatFix topic")->default_val("/fix");
  cmd->add_option("--out", out, "Output TUM file")->required();
  cmd->callback(
      [] { guarded("gnss-track", [] { return runGnssTrack(bag, topic, out, std::cerr); }); });
}

void registerSimulate(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "simulate",
      "Simulate a scenario of the paper's degraded environments into a ROS 1 or ROS 2 bag");
  static sim::SimulateOptions opt;
  static bool list = false, no_lidar = false, no_camera = false, no_wheel = false, no_gnss = false;
  cmd->add_option("--scenario", opt.scenario,
                  "corridor | dark_room | white_wall | stairwell | dust | courtyard");
  cmd->add_option("--seed", opt.seed, "Random seed (same seed, same bag)")->default_val(1);
  cmd->add_option("--duration", opt.duration_s, "Seconds (0 = the scenario's default)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--motion", opt.motion, "walk | uav (default: the scenario's)");
  cmd->add_option("--out", opt.out_bag,
                  "Output bag: FILE.bag (ROS 1), FILE.mcap or FILE.db3 (ROS 2), or a ROS 2 bag "
                  "directory with --format mcap|db3");
  cmd->add_option("--format", opt.format,
                  "bag (ROS 1) | mcap | db3 (ROS 2); default: from the --out name")
      ->check(CLI::IsMember({"bag", "mcap", "db3"}));
  cmd->add_option("--compression", opt.compression,
                  "MCAP chunk compression: none (default, as rosbag2 records) | zstd | lz4")
      ->check(CLI::IsMember({"zstd", "lz4", "none"}));
  cmd->add_option("--split-duration", opt.split_duration_s,
                  "ROS 2 bag directory: start a new split file after this many seconds")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--gt", opt.gt_tum, "Ground truth as TUM");
  cmd->add_option("--camera-model", opt.camera_model, "pinhole | fisheye");
  cmd->add_option("--camera-size", opt.camera_width, "Image width (height scales 5:4)");
  cmd->add_option("--lidar", opt.lidar_model,
                  "LiDAR model: vlp16 (default) | hdl64 (64 beams, ~130k points per sweep) | "
                  "os128 (128 beams, ~260k points per sweep, ouster_ros point layout) | "
                  "mid360 (Livox MID-360-like non-repetitive 360 x 59 deg pattern, 20k points "
                  "per frame as livox_ros_driver2/CustomMsg on /livox/lidar, with its own "
                  "200 Hz IMU on /livox/imu)");
  cmd->add_flag("--no-lidar", no_lidar, "Leave the LiDAR out");
  cmd->add_flag("--no-camera", no_camera, "Leave the camera out");
  cmd->add_flag("--no-wheel", no_wheel, "Leave the wheel encoders out");
  cmd->add_flag("--no-gnss", no_gnss, "Leave the GNSS out");
  static std::vector<std::string> wheel_slip;
  cmd->add_option("--wheel-slip", wheel_slip,
                  "START:END[:FACTOR[:YAW_RATE]] (repeatable): over [START, END) s the wheels "
                  "report FACTOR x the true forward speed (default 2.5) and the yaw rate + "
                  "YAW_RATE rad/s (default 0), while IMU and ground truth follow the true motion; "
                  "replaces the slips drawn from the seed ('none': no slip at all)")
      ->take_all();
  cmd->add_flag("--list", list, "List the scenarios and their sensors");
  cmd->callback([] {
    guarded("simulate", [] {
      if (list) {
        for (const auto& n : sim::scenarioNames()) std::cout << sim::describeScenario(n) << "\n";
        return 0;
      }
      if (opt.scenario.empty() || opt.out_bag.empty())
        throw std::runtime_error("--scenario and --out are required (see --list)");
      if (opt.camera_width > 0) opt.camera_height = opt.camera_width * 4 / 5;
      opt.enable_lidar = !no_lidar;
      opt.enable_camera = !no_camera;
      opt.enable_wheel = !no_wheel;
      opt.enable_gnss = !no_gnss;
      if (!wheel_slip.empty()) opt.wheel_slips = sim::parseWheelSlips(wheel_slip);
      return sim::runSimulate(opt, std::cout, std::cerr);
    });
  });
}

void registerSweep(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "sweep", "Run a grid of deployments x inputs x seeds (docs/sweep.md), locally or on Slurm");
  static sweep::SweepOptions opt;
  static std::vector<std::string> run_task;
  cmd->add_option("SWEEP", opt.sweep_file, "Sweep file (JSON)");
  cmd->add_option("--out", opt.out_dir, "Output directory (plan, jobs, results)");
  cmd->add_option("-j,--jobs", opt.workers, "Local backend: jobs run in parallel")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--backend", opt.backend, "local | slurm")
      ->check(CLI::IsMember({"local", "slurm"}));
  cmd->add_option("--partition", opt.slurm.partition, "Slurm partition");
  cmd->add_option("--time", opt.slurm.time_limit, "Slurm time limit per task (sbatch --time)");
  cmd->add_option("--cpus-per-job", opt.slurm.cpus_per_job, "Slurm CPUs per task")
      ->check(CLI::PositiveNumber);
  static bool no_wait = false;
  cmd->add_flag("--no-wait", no_wait, "Slurm: submit and return (then --collect DIR)");
  cmd->add_option("--bag-cache", opt.bag_cache, "Directory of simulated bags (default OUT/bags)");
  cmd->add_flag("--dry-run", opt.dry_run, "Validate and list the jobs; run nothing");
  cmd->add_option("--seeds", opt.seeds,
                  "Run a slice: these seeds replace every simulated input's (e.g. --seeds 1 2)");
  cmd->add_option("--collect", opt.collect_dir, "Build the results of the sweep in DIR");
  cmd->add_option("--run-task", run_task, "Run one job: DIR INDEX (what each worker runs)")
      ->expected(2);
  cmd->callback([] {
    guarded("sweep", [] {
      opt.slurm.wait = !no_wait;
      if (!run_task.empty()) {
        opt.run_task_dir = run_task[0];
        try {
          opt.run_task_index = std::stol(run_task[1]);
        } catch (const std::exception&) {
          throw std::runtime_error("--run-task: INDEX '" + run_task[1] + "' is not a number");
        }
      }
      return sweep::runSweep(opt, std::cout, std::cerr);
    });
  });
}

}  // namespace

std::string abiVersionString() {
  return std::to_string(SOD_ABI_VERSION_MAJOR) + "." + std::to_string(SOD_ABI_VERSION_MINOR);
}

int exitCode() { return g_exit_code; }

void registerCommands(CLI::App& app) {
  registerPlugins(app);
  registerValidate(app);
  registerRun(app);
  registerPluginCheck(app);
  registerEval(app);
  registerGnssTrack(app);
  registerSimulate(app);
  registerSweep(app);
#ifdef SUPERODOM_WITH_ROS1
  registerRos(app, &g_exit_code);
#endif
#ifdef SUPERODOM_WITH_ROS2
  registerRos2(app, &g_exit_code);
#endif
}

}  // namespace superodom::app
