// Trajectory evaluation: timestamp association, alignment (Umeyama SE(3)/Sim(3), 4-DoF position
// + yaw), absolute trajectory error (ATE) and relative pose error (RPE). The definitions follow
// Sturm et al. (IROS 2012, TUM RGB-D benchmark) and Zhang & Scaramuzza (IROS 2018, "A tutorial
// on quantitative trajectory evaluation for visual(-inertial) odometry"); alignment is Umeyama
// (TPAMI 1991, eqs. 40-42). The estimate is mapped into the ground-truth world:
//   p_gt ~= s * R * p_est + t,   q_aligned = q(R) * q_est.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <utility>
#include <vector>

#include "core/io/trajectory_io.h"

namespace superodom {

enum class AlignmentMode { kNone, kSe3, kSim3, kPosYaw };
// "none" | "se3" | "sim3" | "posyaw"; throws std::invalid_argument otherwise.
AlignmentMode parseAlignmentMode(const std::string& name);
std::string alignmentModeName(AlignmentMode mode);

// The similarity S_gt_est that maps estimate-world coordinates into ground-truth-world ones.
struct Alignment {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  // [m]
  double s = 1.0;
  Eigen::Vector3d apply(const Eigen::Vector3d& p_est) const { return s * (R * p_est) + t; }
};

// Index pairs (est index, gt index) of poses whose stamps differ by at most max_time_diff_s.
// Like evo's associate_trajectories: every stamp of the shorter trajectory is matched to the
// nearest stamp of the longer one. The result is sorted by the shorter trajectory's index.
std::vector<std::pair<size_t, size_t>> associateByTime(const std::vector<StampedPose>& est,
                                                       const std::vector<StampedPose>& gt,
                                                       double max_time_diff_s);

// Least-squares similarity (with_scale) or rigid transform between two point sets of equal size
// (Umeyama 1991). Needs >= 3 non-collinear points; throws std::invalid_argument otherwise.
Alignment alignUmeyama(const std::vector<Eigen::Vector3d>& est,
                       const std::vector<Eigen::Vector3d>& gt, bool with_scale);
// 4-DoF alignment for VIO (gravity makes roll and pitch observable): rotation about z and a
// translation, closed form (the 1-D case of Umeyama, Zhang & Scaramuzza 2018 Sec. IV-B).
// Needs >= 2 points with horizontal spread; throws std::invalid_argument otherwise.
Alignment alignPositionYaw(const std::vector<Eigen::Vector3d>& est,
                           const std::vector<Eigen::Vector3d>& gt);
// Dispatches on mode; kNone gives the identity.
Alignment computeAlignment(const std::vector<Eigen::Vector3d>& est,
                           const std::vector<Eigen::Vector3d>& gt, AlignmentMode mode);
std::vector<StampedPose> applyAlignment(const Alignment& a, const std::vector<StampedPose>& est);

struct ErrorStats {
  size_t count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0;  // std: population
};
ErrorStats computeErrorStats(const std::vector<double>& errors);

struct AteResult {
  std::vector<double> translation_errors;   // |p_gt - p_est| per pose [m]
  std::vector<double> rotation_errors_deg;  // angle of q_gt^-1 * q_est per pose [deg]
  ErrorStats translation;                   // [m]
  ErrorStats rotation_deg;                  // [deg]
};
// est and gt are already associated (same length, pose i of one matches pose i of the other)
// and est is already aligned. Throws std::invalid_argument on a size mismatch or empty input.
AteResult computeAte(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt);

// A pose as a rotation matrix and a position. R is used as given and may be slightly
// non-orthonormal: KITTI files carry 7-digit rotations, and evo (github.com/MichaelGrupp/evo)
// evaluates them as they are (inverse [R^T, -R^T p]); re-orthonormalising them moves the RPE of
// KITTI 00 ORB over 10 m by 2e-7 relative (rmse) and 2e-6 (median).
struct PoseMatrix {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // [m]
};
std::vector<PoseMatrix> toPoseMatrices(const std::vector<StampedPose>& poses);
// R' = R_a R, p' = s R_a p + t (the same map as applyAlignment on StampedPose).
std::vector<PoseMatrix> applyAlignment(const Alignment& a, const std::vector<PoseMatrix>& poses);

using IndexPair = std::pair<size_t, size_t>;

enum class RpeUnit { kMeters, kFrames };
// The pose pairs of the RPE, as evo's RPE metric (evo/core/metrics.py, evo/core/filters.py)
// chooses them; evo_rpe's flag for each field in brackets.
struct RpeOptions {
  double delta = 1.0;               // [m] or [frames] (-d)
  RpeUnit unit = RpeUnit::kMeters;  // (-u m | -u f)
  bool all_pairs = false;           // every pair at delta instead of consecutive ones (--all_pairs)
  // The path lengths (unit kMeters) are those of the reference instead of the (aligned)
  // estimate (--pairs_from_reference; evo's default is the estimate).
  bool pairs_from_reference = false;
  double delta_tol = 0.1;  // all pairs in metres: |path - delta| <= delta_tol * delta (-t)
};

// Pairs by index distance. Consecutive: (0, d), (d, 2d), ... while the end is < n.
// All pairs: (i, i + d) for every i with i + d < n.
std::vector<IndexPair> rpePairsByFrames(size_t n, size_t delta, bool all_pairs);
// Pairs by path length along `positions` [m].
// Consecutive: walking from index 0, the step lengths |p_k - p_{k-1}| are summed; the first
// index where the sum reaches delta (>=) is kept and the sum restarts from 0 there; the kept
// indices are then paired consecutively. The first pair therefore starts where delta metres
// were first reached, not at index 0.
// All pairs: with D_k the path length from index 0 to k, each i is paired with the first j > i
// minimising |D_j - D_i - delta|, if that is <= tol_m.
std::vector<IndexPair> rpePairsByPath(const std::vector<Eigen::Vector3d>& positions, double delta,
                                      double tol_m, bool all_pairs);

struct RpeResult {
  std::vector<IndexPair> pairs;             // (i, j) index pairs evaluated
  std::vector<double> translation_errors;   // [m]
  std::vector<double> rotation_errors_deg;  // [deg]
  ErrorStats translation;
  ErrorStats rotation_deg;
};
// Relative pose error E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) for the reference Q (gt) and the
// estimate P over the pairs of `options`; the translation error is |t(E_ij)| (evo's
// translation part), the rotation error the angle of R(E_ij), taken from the quaternion of
// R(E_ij) as scipy's Rotation.from_matrix builds it (evo's rotation angle).
// Associated inputs as for computeAte. Throws std::invalid_argument if delta <= 0, delta_tol < 0
// or delta is not a whole number of frames; no pair (a trajectory shorter than delta) gives
// count 0.
RpeResult computeRpe(const std::vector<PoseMatrix>& est, const std::vector<PoseMatrix>& gt,
                     const RpeOptions& options);
RpeResult computeRpe(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt,
                     const RpeOptions& options);

// Sum of |p_{k+1} - p_k| [m].
double pathLength(const std::vector<StampedPose>& poses);

}  // namespace superodom
