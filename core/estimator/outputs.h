// The files a run writes into its output directory (docs/outputs.md describes each format):
//   trajectory.tum      IMU-rate state of the IMU odometry (TUM: t x y z qx qy qz qw)
//   trajectory_sd.csv   its standard deviations at IMU rate (position, rotation, velocity)
//   keyframes.tum       every keyframe's final (smoothed) pose as it left the window
//   keyframes.csv       keyframe states, biases and marginal covariances (documented columns)
//   trajectory_enu.tum  keyframes in the GNSS ENU frame, when a W-to-ENU alignment exists
//   report.json         timing, factor counts, health events, summary
// They are one OutputSet (core/io/output_set.h): written into a hidden partial directory and
// published together at the end, report.json last; a run that fails or is killed leaves the
// previous run's outputs as they were. The IMU-rate trajectory and the keyframes stream into
// their files in the partial directory as they come, so memory does not grow with the run (the
// keyframe poses also wait in an anonymous temporary file for trajectory_enu.tum, whose
// alignment is known only at the end).
#pragma once

#include "core/estimator/estimator.h"
#include "core/io/atomic_file.h"
#include "core/io/output_set.h"
#include "core/io/source.h"

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace superodom {

// Which library file a plugin instance ran from: a rebuilt core next to a stale plugin is the
// easiest way to measure the wrong code, so report.json names the file, its size and its
// modification time.
struct PluginProvenance {
  std::string name;     // the deployment's plugin name
  std::string id;       // descriptor id
  std::string version;  // descriptor version
  std::string abi;      // "major.minor" the plugin was built with
  std::string path;     // the resolved library file (absolute)
  uint64_t size_bytes = 0;
  std::string modified_utc;  // ISO 8601, "" when the file system cannot tell
};

// Real time: how the core thread kept up with the IMU (report.json "core").
struct CoreStats {
  uint64_t steps = 0;         // IMU samples the core has stepped through
  uint64_t merged_steps = 0;  // of them, stepped together because the core was > 0.5 s behind
  double max_lag_s = 0;       // the most IMU time the core was behind the newest sample [s]
  // Measurements a plugin's worker skipped because they reached it more than 2 s after the IMU
  // had passed them (the plugin could not keep up, or they arrived late), by plugin.
  std::map<std::string, uint64_t> skipped_behind;
};

struct RunSummary {
  std::string deployment, config, mode, input;
  double input_duration_s = 0, wall_time_s = 0;
  uint64_t measurements = 0, imu_samples = 0;
  // A stop requested (SIGINT/SIGTERM) before the input ended: which signal, and the host time
  // [ns] of the last measurement that went in.
  bool interrupted = false;
  std::string interrupted_by;
  sod_time_ns input_time_reached = 0;
  SourceStats source_stats;
  std::vector<PluginProvenance> plugins;
  std::optional<CoreStats> core;  // real time only
  // A JSON object whose members are added to report.json's top level (a front end's own
  // figures, e.g. a live node's latency); its keys must not collide with the report's own.
  std::string extra_report_json;
};

// The provenance of a loaded library file.
PluginProvenance pluginProvenance(const std::string& name, const std::string& id,
                                  const std::string& version, const std::string& abi,
                                  const std::filesystem::path& path);

class OutputWriter {
 public:
  // Recovers what dead runs left in `directory` (one `log` line each; OutputSet).
  OutputWriter(const std::string& directory, bool imu_rate_trajectory, OutputSet::Log log = {});
  ~OutputWriter();
  OutputWriter(const OutputWriter&) = delete;
  OutputWriter& operator=(const OutputWriter&) = delete;
  // One IMU-rate state with its covariance (appended to trajectory.tum / trajectory_sd.csv).
  void imuState(const NavState& x, const Matrix15d& covariance);
  // One keyframe as it left the window, in order (appended to keyframes.tum / keyframes.csv).
  void keyframe(const KeyframeRecord& k);
  // One more file of the set (e.g. map.pcd), committed with the others by finish().
  void addFile(const std::string& name, std::string content);
  // Writes the remaining files and publishes the set; the keyframes are those passed to
  // keyframe().
  void finish(const Estimator& estimator, const RunSummary& summary);
  std::string fileList() const;
  // Every file name a run's output set may hold.
  static const std::vector<std::string>& memberNames();

 private:
  std::unique_ptr<OutputSet> set_;
  OutputSet::File *trajectory_ = nullptr, *trajectory_sd_ = nullptr;
  OutputSet::File *kf_tum_ = nullptr, *kf_csv_ = nullptr;
  std::string buffer_, sd_buffer_, kf_tum_buffer_, kf_csv_buffer_;
  std::FILE* kf_poses_ = nullptr;  // t, p_W, q_WB (xyzw) of every keyframe, binary
  uint64_t keyframes_ = 0;
  std::optional<NavState> last_keyframe_;
  std::vector<std::pair<std::string, std::string>> extra_files_;
};

// One TUM line "t x y z qx qy qz qw" (seconds with nanosecond digits).
std::string tumLine(sod_time_ns t, const Eigen::Vector3d& p, const Eigen::Quaterniond& q);

}  // namespace superodom
