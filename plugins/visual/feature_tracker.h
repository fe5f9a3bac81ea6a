// Visual front end (paper sec. IV-C): Shi-Tomasi corners spread evenly over the image by a grid,
// pyramidal KLT tracking frame to frame with a forward-backward check, RANSAC on the fundamental
// matrix of the undistorted ("ideal pinhole") coordinates to drop outliers, and KLT left->right
// stereo matching with an epipolar check and triangulation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "camera_model.h"

namespace superodom::visual {

struct FrontEndParams {
  int max_features = 150;            // corners kept per frame
  int grid_cols = 6, grid_rows = 4;  // detection grid: each cell gets max_features / cells
  int min_distance_px = 20;          // minimum spacing between corners [px]
  double quality_level = 0.005;      // relative Shi-Tomasi threshold (of the image's maximum)
  // Absolute floor of the Shi-Tomasi response (see shiTomasiResponse). It keeps sensor noise on
  // a dark or white image from becoming corners.
  double min_corner_response = 2e-4;
  int klt_window_px = 21;
  int klt_pyramid_levels = 3;
  double forward_backward_px = 1.0;  // max forward-backward KLT error [px]
  double ransac_threshold_px = 1.0;  // Sampson distance threshold of the F-matrix RANSAC [px]
  double ransac_confidence = 0.99;
  int border_px = 8;
  double stereo_max_epipolar = 2.0;  // max stereo epipolar error [px]
  int stereo_pyramid_levels = 2;     // fewer levels: the unrectified pair confuses coarse levels
  double stereo_init_depth = 3.0;    // depth of the initial guess of the stereo KLT [m]
  double stereo_min_depth = 0.2, stereo_max_depth = 40.0;  // accepted stereo depth [m]
};

// Intermediate images of shiTomasiResponse, kept between calls: a fresh 640x512 float image
// per frame costs more in page faults than its arithmetic.
struct CornerWorkspace {
  cv::Mat dx, dy, xx, xy, yy;
};

struct TrackedFeature {
  uint64_t id = 0;
  Eigen::Vector2d px;  // distorted pixel in view 0
  Eigen::Vector2d m;   // undistorted normalised coordinates in view 0
  int age = 0;         // number of frames tracked (1 = detected in this frame)
  bool has_stereo = false;
  Eigen::Vector2d m_right = Eigen::Vector2d::Zero();  // undistorted normalised, view 1
  double stereo_depth = 0.0;  // z in C0 from stereo triangulation [m] (when has_stereo)
};

struct FrontEndStats {
  int tracked = 0;          // KLT successes that survived all checks
  int klt_lost = 0;         // failed KLT status / forward-backward / out of image
  int ransac_outliers = 0;  // removed by the fundamental-matrix RANSAC
  int detected = 0;         // new corners
  int stereo_matched = 0;
};

class FeatureTracker {
 public:
  FeatureTracker(const FrontEndParams& params, const CameraModel& cam0);

  // Tracks the features of the previous frame into `gray` (CV_8UC1) and tops up with new
  // corners. Throws std::invalid_argument for an image of the wrong type or size.
  const std::vector<TrackedFeature>& track(const cv::Mat& gray);

  // Stereo matching of the current features into view 1 (KLT left->right, right->left check,
  // epipolar check against T_C0_C1, triangulation). Sets has_stereo / m_right / stereo_depth.
  void matchStereo(const cv::Mat& gray_right, const CameraModel& cam1,
                   const Eigen::Isometry3d& T_C0_C1);

  // Drops the features with these ids (e.g. rejected by the back end).
  void removeFeatures(const std::vector<uint64_t>& ids);
  void reset();

  const std::vector<TrackedFeature>& features() const { return features_; }
  const FrontEndStats& stats() const { return stats_; }
  const FrontEndParams& params() const { return p_; }

 private:
  void detect(const cv::Mat& gray);
  Eigen::Vector2d idealPixel(const Eigen::Vector2d& m) const;

  FrontEndParams p_;
  CameraModel cam0_;
  std::vector<cv::Mat> prev_pyramid_;
  // Buffers reused from frame to frame (the pyramid of two frames ago is rebuilt in place).
  std::vector<cv::Mat> spare_pyramid_, right_pyramid_;
  CornerWorkspace corner_ws_;
  cv::Mat eig_, dil_, mask_;
  std::vector<TrackedFeature> features_;
  uint64_t next_id_ = 1;
  FrontEndStats stats_;
};

// Stereo triangulation (midpoint-free linear least squares) of one correspondence: returns the
// depth z in C0 [m], or a negative value when the rays do not intersect in front of both views.
// Shi-Tomasi corner response: the smaller eigenvalue of the 3x3-averaged structure tensor of the
// intensity gradient, with the gradient in (intensity / 255) per pixel. CV_32F, same size.
cv::Mat shiTomasiResponse(const cv::Mat& gray);
// Same, into `eig`, with the intermediate images kept in `ws` between calls.
void shiTomasiResponse(const cv::Mat& gray, cv::Mat* eig, CornerWorkspace* ws);

double triangulateStereo(const Eigen::Vector2d& m0, const Eigen::Vector2d& m1,
                         const Eigen::Isometry3d& T_C0_C1);

}  // namespace superodom::visual
