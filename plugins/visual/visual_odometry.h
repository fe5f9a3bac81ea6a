// The visual-inertial odometry pipeline of the plugin (paper sec. IV-C): image -> front end ->
// degradation check -> keyframe selection (parallax, track count, max interval) -> sliding
// window with the host's IMU preintegration and predicted pose -> RELATIVE_POSE factor T_B0_B1
// with the window's marginal covariance, inflated when the image is poor, withheld when it is
// unusable (health FAILED with the reason), resumed when the image recovers.
#pragma once

#include <superodom/plugin.hpp>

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
};

struct KeyframePolicy {
  double min_parallax_px = 15;     // mean corner displacement since the last keyframe
  double min_tracked_ratio = 0.6;  // fraction of the last keyframe's corners still tracked
  double max_interval_s = 0.25;    // a keyframe at least this often while tracking [s]
  double min_interval_s = 0.04;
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
  // Keyframe bookkeeping.
  std::optional<sod_time_ns> last_kf_t_;
  std::map<uint64_t, Eigen::Vector2d> last_kf_px_;
  Counters counters_;
  cv::Mat gray_, gray_right_;  // frame buffers reused between frames
};

cv::Mat toGray(const sod_image_view& v);  // throws PluginError on a malformed view
// Same, into *out (its buffer is reused when the size matches).
void toGray(const sod_image_view& v, cv::Mat* out);

}  // namespace superodom::visual
