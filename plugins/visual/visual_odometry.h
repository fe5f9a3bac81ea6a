// The visual-inertial odometry pipeline of the plugin (paper sec. IV-C): image -> front end ->
// degradation check -> keyframe selection (parallax, track count, max interval) -> sliding
// window with the host's IMU preintegration and predicted pose -> RELATIVE_POSE factor T_B0_B1
// with the window's marginal covariance, inflated when the image is poor, withheld when it is
// unusable (health FAILED with the reason), resumed when the image recovers.
#pragma once

#include <superodom/plugin.hpp>

#include <deque>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "camera_model.h"
#include "depth_map.h"
#include "feature_tracker.h"
#include "sliding_window.h"

namespace superodom::visual {

struct DegradationParams {
  double min_brightness = 25;         // mean intensity floor [0..255]: below -> FAILED "too dark"
  double max_brightness = 235;        // above -> FAILED "overexposed"
  double min_contrast = 6;            // intensity standard deviation floor: below -> "textureless"
  int min_features = 20;              // tracked corners floor -> FAILED
  int good_features = 80;             // below -> DEGRADED, covariance x (good / n)^2
  double good_contrast = 20;          // below -> DEGRADED, covariance x (good / contrast)^2
  double good_reprojection_px = 1.0;  // above -> DEGRADED, covariance x (rms / good)^2
  double max_reprojection_px = 3.0;   // above -> FAILED
  int recovery_frames = 3;            // consecutive usable frames before emitting again
  // After the window was reset by an unusable frame (or, with reinit_at_start, at the first
  // frame), no factor until this many keyframes have entered the new window (health DEGRADED
  // "re-initialising"). A young window has no marginalisation prior and its scale rests on the
  // first few depth-anchored landmarks, so consecutive factors from it carry the same-signed
  // scale error, which the core fuses as independent. Off by default: in dark_room the loss
  // against sim_lio shrank with the hold (seed 3: +10.2 / +5.3 / +5.0 / +0.3 % at 0 / 16 / 20 /
  // 30 keyframes), but stairwell and dust lose the VIO after every brief "too few features"
  // reset (sim_full stairwell median of 5 seeds 0.0238 -> 0.0306 m at 30).
  int reinit_keyframes = 0;
  bool reinit_at_start = false;
};

struct KeyframePolicy {
  double min_parallax_px = 15;     // mean corner displacement since the last keyframe
  double min_tracked_ratio = 0.6;  // fraction of the last keyframe's corners still tracked
  double max_interval_s = 0.25;    // a keyframe at least this often while tracking [s]
  double min_interval_s = 0.04;
  // With a LiDAR routed to the plugin, each factor's ends are moved from the keyframes' image
  // times to the nearest LiDAR sweep stamps (where the LiDAR odometry's factors put the core's
  // nodes), so the VIO adds information to existing nodes instead of adding nodes of its own
  // between them. A keyframe farther than max_lidar_offset_s from every sweep stamp keeps its
  // image time.
  bool align_to_lidar = true;
  double max_lidar_offset_s = 0.06;  // [s]
  // The end pieces' uncertainty: true = the host's predicted attitude, velocity and bias
  // covariance blocks and the preintegration noise carried through the pieces' Jacobians, with the
  // two ends' state errors correlated through the IMU transition between them (retimeCovariance);
  // false = the per-axis mean velocity and gyro-bias variances times the shift, ends independent.
  bool retime_state_covariance = true;
  // Move only the factors marked SOD_FACTOR_FLAG_SHARED_INPUT (LiDAR depth in their window): the
  // ones a deployment's weighting.shared_information discounts against the LiDAR odometry's
  // chain, which needs common end times. The others keep their image times (exact, no IMU piece).
  bool align_only_shared_input = true;
};

struct VisualOdometryParams {
  CameraParams camera;                       // view 0
  std::optional<CameraParams> camera_right;  // view 1 of a stereo pair
  FrontEndParams front_end;
  BackEndParams back_end;
  DegradationParams degradation;
  KeyframePolicy keyframes;
  DepthMapParams lidar_depth;
};

// Parses the plugin's params JSON (validated: JSON path + problem, unknown keys are errors).
VisualOdometryParams parseVisualParams(const std::string& params_json);

// The emitted relative-pose covariance C over [dp_B0, dtheta] with the variance of the
// translation along u = t / |t| (t = the factor's translation in B0) multiplied by
// f = (1 + rho) / (1 - rho): C_tt' = C_tt + (f - 1) (u^T C_tt u) u u^T. Directions orthogonal to
// u, the rotation block and the cross terms are unchanged; the update is rank one and positive
// semi-definite, so an SPD C stays SPD. Returns C unchanged for rho = 0 or |t| < min_translation
// (BackEndParams::along_track_correlation). With `conditional` the conditional variance
// 1 / ([u; 0]^T C^-1 [u; 0]) replaces u^T C_tt u: the information along u is divided by f, the
// information on directions C^-1-orthogonal to [u; 0] is unchanged.
Eigen::Matrix<double, 6, 6> inflateAlongTrack(const Eigen::Matrix<double, 6, 6>& C,
                                              const Eigen::Vector3d& t, double rho,
                                              double min_translation, bool conditional = false);

// Image quality of a frame (mean and standard deviation of the intensity, 0..255).
struct ImageQuality {
  double brightness = 0, contrast = 0;
};
ImageQuality measureImageQuality(const cv::Mat& gray);

class VisualOdometry {
 public:
  VisualOdometry(const Host& host, const VisualOdometryParams& params);

  // Processes one camera frame from `sensor` (views in the sensor's frame). Throws PluginError
  // on a malformed frame.
  void onImage(const std::string& sensor, const sod_image_frame& frame);
  // A LiDAR sweep from `sensor` (points in its frame L, T_B_L from the host): deskewed with the
  // host's IMU predictions into the local depth map that gives features their depth prior.
  void onPointCloud(const std::string& sensor, const sod_point_cloud& cloud);

  struct Counters {
    int frames = 0, keyframes = 0, factors = 0, failed_frames = 0;
    int sweeps = 0;             // point clouds kept in the depth map
    int aligned_factors = 0;    // factors moved onto LiDAR sweep stamps
    int held_factors = 0;       // keyframes without a factor while re-initialising
    int depth_priors = 0;       // features given a LiDAR depth (all keyframes)
    int last_depth_priors = 0;  // landmarks with a depth prior in the newest solve
    double last_reprojection_rms_px = 0;
    double last_inflation = 1;
    double last_information_reuse = 1;  // BackEndParams::share_track_information's factor
  };
  const Counters& counters() const { return counters_; }
  sod_health_state health() const { return health_; }

 private:
  void setHealth(sod_health_state s, sod_time_ns t, const std::string& reason);
  // A factor between keyframes at image times, held until the sweep stamps around both ends
  // are known (KeyframePolicy::align_to_lidar), then moved onto them and submitted.
  struct HeldFactor {
    sod_factor f;
    sod_time_ns newest_input = 0;  // image time when it was made
    bool retime = true;            // false: kept at its image times, held only for the order
  };
  void emit(const sod_factor& f, sod_time_ns now);
  void submit(const sod_factor& f);  // to the host, counted
  void flushHeld(sod_time_ns now);
  // The sweep stamp nearest to t within max_lidar_offset_s: nullopt while a later sweep may
  // still come closer; *stamp = t when none is near enough (keep the image time).
  std::optional<sod_time_ns> nearestSweep(sod_time_ns t, sod_time_ns now) const;
  // f (T_B(t0)_B(t1) at image times) moved to T_B(s0)_B(s1) with the host's predicted motion
  // between t and s at each end; false when no prediction is available.
  bool retime(sod_factor* f, sod_time_ns s0, sod_time_ns s1) const;
  // T_Ba_Bb (a < b) from the host's preintegration and its predicted state at a, with the
  // predicted velocity and gyro-bias variances (per axis, mean) at a; *x and *d (if given) get the
  // state and the delta it was made from.
  std::optional<Eigen::Isometry3d> imuMotion(sod_time_ns a, sod_time_ns b, double* var_v,
                                             double* var_bg, sod_imu_state* x = nullptr,
                                             ImuDelta* d = nullptr) const;
  std::deque<sod_time_ns> sweep_stamps_;  // recent LiDAR sweep stamps, increasing
  std::deque<HeldFactor> held_;
  void lazyInit(const std::string& sensor);

  Host host_;
  VisualOdometryParams p_;
  CameraModel cam0_;
  std::optional<CameraModel> cam1_;
  std::unique_ptr<FeatureTracker> tracker_;
  std::unique_ptr<SlidingWindow> window_;
  LidarDepthMap depth_map_;
  std::map<std::string, Eigen::Isometry3d> T_B_L_;  // LiDAR extrinsics by sensor name
  std::string sensor_;
  Eigen::Isometry3d T_B_C0_ = Eigen::Isometry3d::Identity();
  std::optional<Eigen::Isometry3d> T_B_C1_;
  sod_health_state health_ = SOD_HEALTH_OK;
  std::string health_reason_ = "init";
  bool health_reported_ = false;
  int good_streak_ = 0;
  int keyframes_since_reset_ = 0;  // keyframes in the window since it was (re-)initialised
  // A LiDAR depth prior entered the window since it was (re-)initialised: its information stays
  // in the marginalisation prior, so the window's estimate keeps the sweeps' scale until a reset.
  bool depth_since_reset_ = false;
  bool reinitialising_ = false;  // DegradationParams::reinit_keyframes applies
  // Keyframe bookkeeping.
  std::optional<sod_time_ns> last_kf_t_;
  std::map<uint64_t, Eigen::Vector2d> last_kf_px_;
  Counters counters_;
  cv::Mat gray_, gray_right_;  // frame buffers reused between frames
};

// d(A T B) / dT over the ABI's relative-pose tangent [dp (additive, in the first frame),
// dtheta (right)]: dp' = R_A dp - R_A R_T [t_B]x dtheta, dtheta' = R_B^T dtheta. Used to move a
// factor's covariance with its ends (KeyframePolicy::align_to_lidar).
Eigen::Matrix<double, 6, 6> retimeJacobian(const Eigen::Isometry3d& A, const Eigen::Isometry3d& T,
                                           const Eigen::Isometry3d& B);

// The IMU end pieces of a retimed factor (KeyframePolicy::align_to_lidar), as first-order error
// models. Error state of the host's prediction at a piece's start: [dtheta_B (right), dv_W, db_a,
// db_g] (12, the sod_imu_state tangent without the position, which a relative motion does not
// see). A piece's tangent is the relative-pose one [dt (additive, in its first frame), dphi
// (right)].
using Matrix12d = Eigen::Matrix<double, 12, 12>;
struct ImuPiece {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();                          // T_Ba_Bb
  Eigen::Matrix<double, 6, 12> J_state = Eigen::Matrix<double, 6, 12>::Zero();  // d tangent / d x_a
  Eigen::Matrix<double, 6, 6> noise = Eigen::Matrix<double, 6, 6>::Zero();      // preintegration's
};
// T_Ba_Bb (a < b) from the state at a (attitude R_WA, velocity v_W, biases b_a, b_g) and the
// host's preintegration d over [a, b] with its first-order bias correction: t = R_WA^T (v dt +
// g dt^2 / 2) + alpha(b), R = gamma(b_g); J_state its Jacobian, noise the [alpha, gamma] block of
// d.covariance.
ImuPiece imuPiece(const Eigen::Matrix3d& R_WA, const Eigen::Vector3d& v_W,
                  const Eigen::Vector3d& b_a, const Eigen::Vector3d& b_g, const ImuDelta& d);
// First-order transition of the 12-dim error state from a to b over d (from the state at a):
// dtheta_b = gamma^T dtheta_a + Jg dbg, dv_b = dv_a - R_WA [beta]x dtheta_a + R_WA (Ja dba + Jg'
// dbg), biases constant; *noise_map (12x6) maps d's [gamma, beta] noise onto the error at b.
Matrix12d imuTransition(const Eigen::Matrix3d& R_WA, const ImuDelta& d,
                        Eigen::Matrix<double, 12, 6>* noise_map = nullptr);
// d(A T B) over the relative-pose tangent, with respect to A's tangent (dA) and B's (dB); and the
// tangent of P^-1 with respect to P's (inverseJacobian).
Eigen::Matrix<double, 6, 6> composeJacobianA(const Eigen::Isometry3d& A,
                                             const Eigen::Isometry3d& TB);
Eigen::Matrix<double, 6, 6> composeJacobianB(const Eigen::Isometry3d& AT);
Eigen::Matrix<double, 6, 6> inverseJacobian(const Eigen::Isometry3d& P);
// The covariance the two end pieces add to a retimed factor A T B: piece p (0: A, 1: B) was
// integrated forward over [a_p, b_p] (inverted[p]: used as its inverse), K[p] = d(A T B) / d(its
// forward tangent). The state errors at a_0 and a_1 are one error carried by Phi (imuTransition
// over [a_0, a_1]) plus that interval's noise: joint covariance [P, P Phi^T; Phi P, Phi P Phi^T +
// N Q N^T] with P the host's predicted covariance at a_0 (12x12 block).
Eigen::Matrix<double, 6, 6> retimeCovariance(const ImuPiece piece[2],
                                             const Eigen::Matrix<double, 6, 6> K[2],
                                             const Matrix12d& P0, const Matrix12d& Phi,
                                             const Matrix12d& Q01);
// sod_imu_delta -> ImuDelta (dt from the stamps).
ImuDelta toImuDelta(const sod_imu_delta& d);

cv::Mat toGray(const sod_image_view& v);  // throws PluginError on a malformed view
// Same, into *out (its buffer is reused when the size matches).
void toGray(const sod_image_view& v, cv::Mat* out);

}  // namespace superodom::visual
