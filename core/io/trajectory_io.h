// Trajectory files: readers for the TUM, KITTI and EuRoC ground-truth formats and a TUM writer.
// A trajectory is a list of stamped poses T_W_B (position p_W of the body in the world frame and
// orientation q_W_B), sorted by time as the file gives them.
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom {

struct StampedPose {
  sod_time_ns t = 0;                                      // [ns]
  Eigen::Vector3d p = Eigen::Vector3d::Zero();            // p_W [m]
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // q_W_B, unit norm
};

// One transform of a TF tree, T_parent_child: p_parent = q * p_child + p (geometry_msgs/
// TransformStamped: header.frame_id is the parent, child_frame_id the child).
struct StampedTransform {
  sod_time_ns t = 0;  // header.stamp [ns]
  std::string parent, child;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();            // [m]
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // unit norm
};

// Thrown for unreadable or malformed trajectory files; what() is "<file>:<line>: <problem>".
class TrajectoryFormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Seconds (decimal or scientific text, as TUM files carry them) to integer nanoseconds, without
// the ~100 ns rounding of a double at epoch-sized values. Throws std::invalid_argument.
sod_time_ns parseSecondsToNs(const std::string& text);
// Integer nanoseconds to "<s>.<9 digits>" (exact).
std::string formatNsAsSeconds(sod_time_ns t);

// TUM RGB-D: one pose per line "t x y z qx qy qz qw" (t in seconds); '#' starts a comment;
// blank lines are ignored. Quaternions are normalised; a zero quaternion is an error.
std::vector<StampedPose> readTumTrajectory(const std::string& path);
// KITTI odometry: 12 numbers per line, the row-major 3x4 [R|t]. Stamps come from `times_path`
// (one time in seconds per line, same count) or, when empty, index * 0.1 s. The quaternions are
// of R projected onto SO(3); `raw_rotations`, when given, receives each R as the file has it.
std::vector<StampedPose> readKittiTrajectory(const std::string& path,
                                             const std::string& times_path = "",
                                             std::vector<Eigen::Matrix3d>* raw_rotations = nullptr);
// EuRoC ASL ground truth (state_groundtruth_estimate0/data.csv) and the OpenVINS layout:
// "timestamp[ns], px, py, pz, qw, qx, qy, qz[, more columns]"; '#' lines are headers.
std::vector<StampedPose> readEurocGroundTruth(const std::string& path);
// format: "tum" | "kitti" | "euroc". times_path is used by "kitti" only.
std::vector<StampedPose> readTrajectory(const std::string& path, const std::string& format,
                                        const std::string& times_path = "");

// TUM text of `poses`, stamps exact to the nanosecond, positions and quaternions with 9 digits.
std::string formatTumTrajectory(const std::vector<StampedPose>& poses);
// Writes formatTumTrajectory() atomically (see atomic_file.h). Throws FileWriteError.
void writeTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses);

}  // namespace superodom
