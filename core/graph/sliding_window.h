// IMU-centric sliding-window factor graph (paper Sec. IV-A, Fig. 2): nodes at keyframe times
// with pose, velocity and IMU bias; IMU preintegration factors between consecutive nodes; the
// odometry engines' factors (relative pose, absolute position/pose, body velocity) on node
// times; and a linear prior from marginalising old nodes (Schur complement), so the cost of a
// solve stays bounded by the window size.
//
// Parameter blocks per node (see pose_manifold.h): pose[7] = (p_W, q_WB xyzw) on the
// PoseManifold (right perturbation, lifted Jacobians), velocity[3] = v_W, bias[6] = (b_a, b_g).
// One optional T_E_W[4] = (yaw, t_E) block aligns W with a local ENU frame for GNSS factors.
//
// Determinism: Ceres runs single-threaded with a dense solver and, by default
// (WindowOptions::deterministic), without a wall-clock limit, so the same inputs give the same
// output bytes on every run.
//
// Bias handling (VINS-Mono practice): factors use the first-order bias correction of the
// preintegration; before each solve, a preintegration whose linearisation bias is further than
// the rebias thresholds from node i's current bias is re-integrated (the shared
// ImuPreintegration object passed to addNode is modified in place).
#pragma once

#include <ceres/crs_matrix.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "core/config/deployment.h"
#include "core/graph/marginalization_factor.h"
#include "core/graph/pose_manifold.h"
#include "core/imu/nav_state.h"
#include "core/imu/preintegration.h"

namespace superodom {

class ImuFactor;
class GaugeAnchorFactor;

struct WindowOptions {
  size_t window_size = 10;             // the runtime marginalises when size() > window_size
  int max_iterations = 10;             // Levenberg-Marquardt iterations per solve
  double max_solve_time_s = 0.05;      // wall-clock limit, applied only when !deterministic
  double gravity = 9.81;               // [m/s^2], g_W = (0, 0, -gravity)
  ImuNoise noise;                      // for reference; factors use each preintegration's noise
  bool estimate_enu_alignment = true;  // false: T_E_W is held at its initial value
  // T_E_W is estimated until the ENU fixes span this horizontal baseline [m], then held for
  // good (0: never held). While it is free, W's position and yaw and T_E_W share a gauge that
  // only the gauge anchor holds, and the anchor then also holds back the fixes' corrections;
  // once it is held, every fix observes the pose in W directly and the anchor is dropped.
  double enu_freeze_baseline = 0.0;
  double rebias_threshold_acc = 0.1, rebias_threshold_gyro = 0.01;  // [m/s^2], [rad/s]
  bool deterministic = true;  // no wall-clock limit (byte-identical replay)
  // false: the LOAM-like baseline (paper's "without IMU bias feedback"). No IMU factors enter
  // the window; consecutive nodes are linked only by a very weak relative-pose guess (the IMU
  // prediction, sigmas below) that fixes the gauge of nodes no odometry factor reaches;
  // velocity and bias blocks are held constant (the caller sets velocities, see setVelocity).
  bool imu_factors = true;
  // Holds the oldest node's position and yaw (the gauge of IMU + relative factors) during each
  // solve, see gauge_anchor_factor.h. Off for good once a factor observes the pose in W
  // (absolute pose, or absolute position not in ENU).
  bool anchor_gauge = true;
  double anchor_sigma_position = 0.05;         // [m]
  double anchor_sigma_yaw = 0.005;             // [rad]
  double weak_link_sigma_translation = 100.0;  // [m]
  double weak_link_sigma_rotation = 10.0;      // [rad]
};

class SlidingWindowGraph {
 public:
  struct SolveReport {
    int iterations = 0;
    double initial_cost = 0.0, final_cost = 0.0, time_ms = 0.0;
    bool usable = false;
  };

  explicit SlidingWindowGraph(const WindowOptions& options);
  ~SlidingWindowGraph();
  SlidingWindowGraph(const SlidingWindowGraph&) = delete;
  SlidingWindowGraph& operator=(const SlidingWindowGraph&) = delete;

  // Clears the graph and starts it with the first node x0 and a prior N(x0, prior_covariance)
  // over [dp_W, dtheta_B, dv_W, db_a, db_g]. Throws std::invalid_argument for a covariance that
  // is not symmetric positive definite.
  void initialize(const NavState& x0, const Eigen::Matrix<double, 15, 15>& prior_covariance);

  // Appends a node with initial guess `guess` and the IMU factor from the newest node. The
  // preintegration must span exactly newest().t -> guess.t (within 1 us). Throws
  // std::invalid_argument / std::logic_error (before initialize()). Without imu_factors the
  // preintegration is not used (it may be null) and the weak link is added instead.
  void addNode(const NavState& guess, std::shared_ptr<ImuPreintegration> from_previous);

  bool hasNode(int64_t t) const;
  std::vector<int64_t> nodeTimes() const;
  size_t size() const { return nodes_.size(); }

  // Factor adders return a factor id (unique in this graph). Node times must exist
  // (std::invalid_argument otherwise); covariances must be symmetric positive definite;
  // loss_param is the robust-loss scale in whitened units (> 0 unless loss is kNone).
  int addRelativePose(int64_t t0, int64_t t1, const Eigen::Vector3d& t_B0_B1,
                      const Eigen::Quaterniond& q_B0_B1, const Eigen::Matrix<double, 6, 6>& cov,
                      RobustLoss loss, double loss_param);
  int addAbsolutePosition(int64_t t, const Eigen::Vector3d& p, const Eigen::Vector3d& lever_B,
                          bool in_enu, const Eigen::Matrix3d& cov, RobustLoss loss,
                          double loss_param);
  int addAbsolutePose(int64_t t, const Eigen::Vector3d& p_W, const Eigen::Quaterniond& q_WB,
                      const Eigen::Matrix<double, 6, 6>& cov, RobustLoss loss, double loss_param);
  int addBodyVelocity(int64_t t, const Eigen::Vector3d& v_B, const Eigen::Matrix3d& cov,
                      RobustLoss loss, double loss_param);

  // Re-integrates drifted preintegrations, then runs Levenberg-Marquardt over the window.
  SolveReport solve();

  // Folds the oldest node and every factor touching it into a linear prior on the blocks they
  // connect to (linearised at the current estimate). Throws std::logic_error with < 2 nodes.
  void marginalizeOldest();

  NavState state(size_t i) const;  // i = 0 is the oldest node; std::out_of_range otherwise
  // Overwrites node i's velocity v_W [m/s] (the LOAM-like mode's finite-difference velocity).
  void setVelocity(size_t i, const Eigen::Vector3d& v_W);
  NavState newest() const;
  // Marginal covariance of node i over [dp_W, dtheta_B, dv_W, db_a, db_g] from the window's
  // information matrix (Gauss-Newton J^T J at the current estimate, priors included).
  // Up to kDenseCovarianceMaxNodes nodes from a dense QR of the window's Jacobian (the reference
  // the shipped configurations were validated with); beyond, from a QR done block by block along
  // the chain of nodes, whose cost grows linearly with the window instead of cubically.
  Eigen::Matrix<double, 15, 15> covariance(size_t i) const;
  enum class CovarianceMethod { kDense, kBanded };
  Eigen::Matrix<double, 15, 15> covariance(size_t i, CovarianceMethod method) const;
  static constexpr size_t kDenseCovarianceMaxNodes = 16;

  // (yaw [rad], t_E [m]) of T_E_W once an ENU factor has been added.
  std::optional<std::pair<double, Eigen::Vector3d>> enuAlignment() const;

  // Introspection (tests, diagnostics).
  size_t numFactors() const { return factors_.size(); }
  size_t priorDimension() const;  // total residual rows of the marginalisation priors
  const WindowOptions& options() const { return options_; }

 private:
  struct Node {
    int64_t t = 0;
    double pose[7];
    double velocity[3];
    double bias[6];
  };
  struct Factor {
    int id = 0;
    std::unique_ptr<ceres::CostFunction> cost;
    std::unique_ptr<ceres::LossFunction> loss;
    std::vector<BlockInfo> blocks;
    std::shared_ptr<ImuPreintegration> preintegration;  // IMU factors only
    ImuFactor* imu = nullptr;                           // IMU factors only
  };

  Node& nodeAt(int64_t t, const char* who);
  int addFactor(std::unique_ptr<ceres::CostFunction> cost, RobustLoss loss, double loss_param,
                std::vector<BlockInfo> blocks, const char* who);
  void rebias();
  // for_solve: the problem the solver sees, with velocity/bias blocks constant without
  // imu_factors and with the gauge anchor. Otherwise (the covariance) every block keeps its
  // Jacobian columns and the anchor is left out.
  std::unique_ptr<ceres::Problem> buildProblem(bool for_solve) const;
  void resetAnchor();
  std::vector<BlockInfo> allBlocks() const;
  // covariance(i, kBanded): the scaled 15x15 block of node i; fills `d` with the column scaling.
  Eigen::Matrix<double, 15, 15> bandedCovariance(const ceres::CRSMatrix& crs, size_t i,
                                                 double ridge, Eigen::VectorXd& d) const;
  static void writeNode(const NavState& x, Node* n);
  static NavState readNode(const Node& n);

  WindowOptions options_;
  PoseManifold pose_manifold_;
  std::deque<std::unique_ptr<Node>> nodes_;
  std::vector<Factor> factors_;
  std::vector<std::unique_ptr<MarginalizationFactor>> priors_;
  double enu_[4] = {0, 0, 0, 0};
  // Without imu_factors: the initial prior's covariance of [v_W, b_a, b_g], reported for every
  // node since nothing in the window estimates those blocks.
  Eigen::Matrix<double, 9, 9> held_covariance_ = Eigen::Matrix<double, 9, 9>::Identity();
  bool enu_used_ = false;
  bool world_absolute_ = false;  // a factor observes the pose in W: no gauge to anchor
  bool enu_held_ = false;  // T_E_W held constant (ENU fixes then observe W, like world_absolute_)
  double enu_first_fix_[2] = {0, 0};  // first ENU fix, x-y [m], for the baseline
  std::unique_ptr<GaugeAnchorFactor> anchor_;
  int next_id_ = 1;
};

}  // namespace superodom
