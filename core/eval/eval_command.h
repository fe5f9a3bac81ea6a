// The `superodom eval` and `superodom gnss-track` commands as library functions (the CLI parses
// the flags into these structs and forwards the streams).
#pragma once

#include <ostream>
#include <string>

namespace superodom {

struct EvalOptions {
  // Each trajectory is a file, or a bag topic (core/eval/bag_trajectory.h): BAG:TOPIC for
  // PoseStamped / PoseWithCovarianceStamped / Odometry, BAG:/tf:PARENT.CHILD for a TF chain.
  std::string est;             // estimate
  std::string gt;              // ground truth
  std::string format = "tum";  // files: tum | kitti | euroc (euroc: gt is an ASL csv, est TUM)
  std::string align = "se3";   // se3 | sim3 | posyaw | none
  std::string plot;            // optional FILE.png or FILE.svg
  // RPE pairs as evo_rpe chooses them (trajectory_eval.h RpeOptions): -d, -u, --all_pairs,
  // --pairs_from_reference, -t.
  double rpe_delta = 1.0;
  std::string rpe_unit = "m";  // m (path length) | f (frames; "frames" is accepted too)
  bool rpe_all_pairs = false;
  bool rpe_pairs_from_reference = false;  // path lengths of the ground truth, not the estimate
  double rpe_delta_tol = 0.1;             // all pairs in metres: relative tolerance on delta
  bool json = false;                      // JSON on `out` instead of the table
  double max_time_diff = 0.01;            // association tolerance [s]
  std::string gt_times;                   // kitti: times file for both trajectories (optional)
  // Errors in the x-y plane only: z of both trajectories is set to 0 after association, before
  // alignment. For references whose vertical is not usable, e.g. a single-frequency GNSS track
  // (the Husky bag's altitude wanders by 35 m over a loop that ends where it began).
  bool horizontal = false;
};

// Associates, aligns, and reports ATE and RPE. Returns 0 on success, 1 on bad input (one
// message on `err`), 2 when too few poses could be associated.
int runEval(const EvalOptions& options, std::ostream& out, std::ostream& err);

// Converts the sensor_msgs/NavSatFix messages on `topic` of a ROS1 bag into a TUM trajectory of
// the antenna in a local East-North-Up frame (GeographicLib::LocalCartesian on WGS-84) whose
// origin is the first fix with status >= 0; fixes with status < 0 (no fix) or non-finite
// coordinates are skipped; orientation is identity. Returns 0 on success, 1 on error.
int runGnssTrack(const std::string& bag, const std::string& topic, const std::string& out_tum,
                 std::ostream& err);

}  // namespace superodom
