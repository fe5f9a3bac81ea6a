// Depth from LiDAR for the visual features (paper sec. IV-C, "depth-enhanced" VIO): the plugin
// receives the point clouds itself, deskews every sweep with the host's IMU predictions, keeps
// the last few sweeps as a short local depth map, projects it into the keyframe's camera and
// gives a feature near projected points a depth (ray / local-plane intersection) with its
// uncertainty. Frames: L LiDAR, B body (IMU) at a time, C camera; T_A_B maps B to A.
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <deque>
#include <functional>
#include <optional>
#include <vector>

namespace superodom::visual {

struct DepthMapParams {
  bool enabled = true;
  int keep_sweeps = 3;           // sweeps in the local depth map
  double deskew_step_s = 0.01;   // pose samples across a sweep for deskewing [s]
  double search_radius_px = 12;  // neighbours of a feature in the image (ideal pixels) [px]
  int min_points = 3;            // neighbours needed for a local plane
  int max_points = 8;            // nearest neighbours used
  double max_plane_rms = 0.05;   // local plane fit residual ceiling [m]
  double front_gap = 0.3;        // points beyond (1 + gap) x the nearest depth are occluded
  double range_sigma = 0.02;     // LiDAR range noise [m]
  double relative_sigma = 0.01;  // extrinsic, time sync and prediction error, x depth
  double min_depth = 0.3, max_depth = 40.0;  // [m]
  // Ray vs plane normal: grazing planes give no depth. An error e of the depth map across the
  // plane (lateral pose, deskew, extrinsic) moves the ray's intersection by e / cos along the
  // ray; on a corridor's side walls (cos < 0.4) that made the few depth-anchored landmarks pull
  // the LiDAR-degenerate axis (sim_full corridor seed 2: 0.105 m at 0.15, 0.019 m at 0.4, the
  // same as without LiDAR depth).
  double min_incidence_cos = 0.4;
};

// A depth prior of one feature: z in the camera [m] and its standard deviation [m].
struct FeatureDepth {
  double depth = 0, sigma = 0;
  int points = 0;  // LiDAR points in the local plane
};

class LidarDepthMap {
 public:
  // Pose of B at time t in the IMU odometry's world frame (host predictions), or nullopt.
  using PoseAt = std::function<std::optional<Eigen::Isometry3d>(sod_time_ns)>;

  explicit LidarDepthMap(const DepthMapParams& p) : p_(p) {}

  // Deskews a sweep (points in L, per-point time offsets when given) into B at the sweep stamp
  // c.t and keeps it. Returns false (nothing kept) when no prediction covers the sweep.
  bool addSweep(const sod_point_cloud& c, const Eigen::Isometry3d& T_B_L, const PoseAt& pose_at);

  // Projects the kept sweeps into the camera at time t (T_W_Bt = pose_at(t) and T_B_C) with the
  // relative motion T_Bt_Bs = T_W_Bt^-1 T_W_Bs from the same predictions. Returns the number of
  // points projected (0: no depth this frame).
  int prepare(sod_time_ns t, const Eigen::Isometry3d& T_B_C, double focal_px,
              const PoseAt& pose_at);

  // Depth of the feature with undistorted normalised coordinates m (after prepare).
  std::optional<FeatureDepth> depthOf(const Eigen::Vector2d& m) const;

  size_t sweeps() const { return sweeps_.size(); }
  void reset() {
    sweeps_.clear();
    projected_.clear();
    start_.clear();
  }

 private:
  struct Sweep {
    sod_time_ns t;
    std::vector<Eigen::Vector3f> p_B;  // deskewed into B at t [m]
  };
  struct Projected {
    Eigen::Vector2f uv;   // ideal pixel: focal * (x/z, y/z) [px]
    Eigen::Vector3f p_C;  // [m]
  };
  DepthMapParams p_;
  std::deque<Sweep> sweeps_;
  // Image-plane grid of the projected points (cell = search radius) over |m| <= kMaxTan,
  // filled by counting sort: the points of cell c are projected_[start_[c] .. start_[c + 1]).
  static constexpr double kMaxTan = 2.0;
  double focal_ = 1, cell_ = 1;
  int side_ = 0;  // cells per side
  std::vector<Projected> projected_, scratch_;
  std::vector<int> cell_of_, start_;
};

}  // namespace superodom::visual
