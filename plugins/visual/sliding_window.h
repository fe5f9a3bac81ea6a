// Sliding-window visual-inertial back end (paper sec. IV-C): keyframe states (pose, velocity,
// biases), landmarks with inverse depth anchored in their first keyframe, reprojection + stereo
// + depth-prior residuals, IMU preintegration residuals, the IMU odometry's pose prior, and a
// Schur-complement marginalisation prior of the oldest keyframe (as in VINS-Mono). After each
// solve it returns the relative pose of the two newest keyframes with its marginal covariance
// (landmarks eliminated by Schur complement, window information inverted).
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <unordered_map>
#include <vector>

#include "vio_factors.h"

namespace superodom::visual {

struct BackEndParams {
  int window_size = 8;               // keyframes kept; the oldest is marginalised beyond this
  double pixel_sigma = 1.0;          // reprojection noise [px]
  double huber_px = 2.0;             // Huber threshold of the reprojection residual [px]
  int max_iterations = 6;            // Levenberg-Marquardt iterations per keyframe
  double acc_random_walk = 3.0e-3;   // [m/s^3/sqrt(Hz)]
  double gyro_random_walk = 1.9e-5;  // [rad/s^2/sqrt(Hz)]
  double outlier_px = 4.0;           // landmarks with a larger reprojection error are dropped
  double min_depth = 0.1, max_depth = 60.0;  // [m]
  double min_triangulation_deg = 1.0;        // parallax needed to triangulate a mono landmark
  double default_depth = 4.0;                // initial depth of an untriangulated landmark [m]
  // Ceiling of the emitted standard deviations: along directions the images (and LiDAR depth)
  // do not observe (monocular scale, a single keyframe pair without parallax) the visual
  // information is zero, and the factor says "no information" with this much uncertainty.
  double max_output_sigma_translation = 1.0;  // [m]
  double max_output_sigma_rotation = 0.5;     // [rad]
  // Emit the visual-only estimate of T_B0_B1 (one Gauss-Newton step of the visual terms alone
  // from the window's solution) rather than the window's fused estimate. The fused estimate's
  // accuracy comes from the IMU terms and the host's pose priors, which the core already has;
  // emitted with the visual-only covariance it would hand the core its own IMU information a
  // second time (tests/visual/test_vio_consistency.cpp: mean NEES 0.3 instead of ~2.6).
  bool visual_only_estimate = true;
  // Consecutive factors are computed from overlapping windows: a landmark tracked over n
  // keyframes of the window informs every one of the n - 1 relative poses between them, and
  // the core, which treats the factors as independent, would add its information n - 1 times.
  // With this on the emitted covariance is multiplied by the window's mean (n - 1) over the
  // reprojection terms (the information each factor may claim as its own share).
  bool share_track_information = true;
  // Along-track correlation of consecutive factors (applied to the emitted factor, see
  // inflateAlongTrack in visual_odometry.h): the lag-1 correlation rho of consecutive factors'
  // translation errors along the motion. The core takes consecutive factors as independent, so
  // along the motion it over-counts their information by (1 + rho) / (1 - rho) (the variance of
  // a long sum of an AR(1) sequence); the translational variance along the factor's own
  // translation is multiplied by that, the orthogonal directions and the rotation keep theirs.
  // 0 = off; in [0, 0.95]. Factors that move less than along_track_min_translation [m] are
  // left as they are (no direction to speak of).
  double along_track_correlation = 0.0;
  double along_track_min_translation = 0.01;  // [m]
  // false: the marginal variance along u is multiplied (u^T C_tt u). true: the conditional one
  // (1 / u^T C^-1 u, the information along u when the other five components are known), i.e.
  // the information the core gets along the motion is divided by the factor; for a covariance
  // with strong translation-rotation correlation the marginal form also removes most of the
  // lateral and rotation information (corridor: marginal 2.4 m, conditional 0.11 m).
  bool along_track_conditional = false;
  // Used when the host's predicted covariance is not positive definite.
  double fallback_position_sigma = 0.1;   // [m]
  double fallback_rotation_sigma = 0.05;  // [rad]
  double fallback_velocity_sigma = 0.5;   // [m/s]
  double fallback_acc_bias_sigma = 0.1, fallback_gyro_bias_sigma = 0.01;
};

struct FeatureObservation {
  uint64_t id = 0;
  Eigen::Vector2d m;  // undistorted normalised coordinates in camera 0
  bool has_stereo = false;
  Eigen::Vector2d m_right = Eigen::Vector2d::Zero();
  bool has_depth_prior = false;       // e.g. from the LiDAR depth map
  double depth = 0, depth_sigma = 0;  // [m]
};

struct KeyframeInput {
  int64_t t = 0;  // [ns]
  // IMU-predicted state: initial value and E_imuodom^prior.
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero(), b_a = Eigen::Vector3d::Zero(),
                  b_g = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 15, 15> covariance = Eigen::Matrix<double, 15, 15>::Zero();
  std::optional<ImuDelta> imu_from_previous;  // preintegration from the previous keyframe
  std::vector<FeatureObservation> features;
};

struct WindowResult {
  bool has_relative_pose = false;
  int64_t t0 = 0, t1 = 0;
  // Visual-only estimate (BackEndParams::visual_only_estimate) or the window's fused one.
  Eigen::Isometry3d T_B0_B1 = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_B0_B1_fused = Eigen::Isometry3d::Identity();  // the window's solution
  // Covariance of T_B0_B1 over [dp_B0, dtheta] from the visual (and LiDAR-depth) information of
  // the window only: the IMU terms, the IMU pose priors and the marginalisation prior (which
  // mixes IMU information in) help the solve but are not counted, since the core fuses the IMU
  // itself.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  int num_depth_priors = 0;  // landmarks with a LiDAR depth prior in the solve
  double reprojection_rms_px = 0;
  int num_landmarks = 0;  // landmarks in the solve
  int num_visual_residuals = 0;
  double information_reuse = 1;    // the factor applied by share_track_information (>= 1)
  std::vector<uint64_t> outliers;  // landmark ids removed after the solve
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();  // newest keyframe estimate
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();
};

class SlidingWindow {
 public:
  SlidingWindow(const BackEndParams& params, const Eigen::Isometry3d& T_B_C0, double focal_px);
  void setStereo(const Eigen::Isometry3d& T_B_C1) { T_B_C1_ = T_B_C1; }

  WindowResult addKeyframe(const KeyframeInput& kf);
  void reset();
  size_t size() const { return kfs_.size(); }

 private:
  struct Keyframe {
    uint64_t uid;
    int64_t t;
    double pose[7];
    double vb[9];
    std::optional<ImuDelta> imu;  // from the previous keyframe
    Eigen::Vector3d prior_p;
    Eigen::Quaterniond prior_q;
    Eigen::Matrix<double, 6, 6> prior_cov;
    bool vb_prior = false;
    Eigen::Matrix<double, 9, 1> vb0;
    Eigen::Matrix<double, 9, 9> vb_cov;
  };
  struct Landmark {
    uint64_t id;
    uint64_t anchor;  // keyframe uid
    Eigen::Vector2d m_anchor;
    double rho = 0.25;
    bool initialised = false;
    bool stereo = false;
    Eigen::Vector2d m_right;
    bool depth_prior = false;
    double prior_rho = 0, prior_sigma = 0;
    std::map<uint64_t, Eigen::Vector2d> obs;  // keyframe uid -> m (excluding the anchor)
  };
  struct MarginalPrior {
    std::vector<uint64_t> kfs;  // each contributes pose (6) + vb (9) tangent dims
    std::vector<double> x0;     // 16 per keyframe: pose[7], vb[9]
    Eigen::MatrixXd J;
    Eigen::VectorXd r0;
  };
  struct Term {
    std::shared_ptr<ceres::CostFunction> cost;
    std::shared_ptr<ceres::LossFunction> loss;
    std::vector<double*> blocks;
    uint64_t landmark = 0;  // reprojection terms: the landmark id (0 otherwise)
    bool visual = false;
  };

  Keyframe* find(uint64_t uid);
  void triangulatePending();
  std::vector<Term> buildTerms(bool with_marginal_prior);
  // `terms`: the window's terms at the current estimate (as solved, outliers removed).
  void marginaliseOldest(const std::vector<Term>& terms);
  // Visual-only covariance of the two newest keyframes' relative pose (see WindowResult), and
  // in *step the visual-only Gauss-Newton correction of T_B0_B1 over [dp_B0, dtheta].
  Eigen::Matrix<double, 6, 6> relativeCovariance(const std::vector<Term>& terms,
                                                 Eigen::Matrix<double, 6, 1>* step);
  // Mean over the reprojection terms of (keyframes observing the term's landmark - 1), >= 1.
  double informationReuse(const std::vector<Term>& terms) const;
  // linearise() over a list of terms.
  static void lineariseTerms(const std::vector<Term>& terms,
                             const std::unordered_map<const double*, std::pair<int, int>>& index,
                             int dim, Eigen::MatrixXd* H, Eigen::VectorXd* g);

  BackEndParams p_;
  Eigen::Isometry3d T_B_C0_;
  std::optional<Eigen::Isometry3d> T_B_C1_;
  double focal_;
  std::deque<Keyframe> kfs_;
  std::unordered_map<uint64_t, Landmark> lms_;
  std::optional<MarginalPrior> prior_;
  uint64_t next_uid_ = 1;
  std::shared_ptr<ceres::Manifold> pose_manifold_ = std::make_shared<PoseManifold>();
};

// Linearises terms at the current values: H = J^T J and g = J^T r over the tangent spaces of the
// indexed blocks (offset, tangent size; 7-parameter blocks use PoseManifold). Blocks not in the
// index are held fixed. Robust losses reweight as in Ceres' first-order correction.
void linearise(const std::vector<std::shared_ptr<ceres::CostFunction>>& costs,
               const std::vector<std::shared_ptr<ceres::LossFunction>>& losses,
               const std::vector<std::vector<double*>>& blocks,
               const std::unordered_map<const double*, std::pair<int, int>>& index, int dim,
               Eigen::MatrixXd* H, Eigen::VectorXd* g);

}  // namespace superodom::visual
