// Registration of a source cloud to a target cloud with the LiDAR odometry's own steps
// (voxel downsampling, PCA features, dynamic octree map, multi-metric ICP, degeneracy-aware
// covariance). Used by superodom-lidar-align and the real-scan tests.
#pragma once

#include "degeneracy.h"
#include "dynamic_octree_map.h"
#include "multi_metric_icp.h"
#include "pca_features.h"

#include <vector>

namespace superodom {
namespace lidar {

struct RegistrationParams {
  double source_voxel_size = 0.25;  // downsampling of the source [m]
  size_t source_max_points = 10000;
  PcaFeatureParams features;
  DynamicOctreeMapParams map;
  IcpParams icp;
  DegeneracyParams degeneracy;
};

struct RegistrationResult {
  IcpResult icp;                   // icp.T = T_target_source
  DegeneracyResult degeneracy;     // over [dp_target, dtheta_source]
  Mat6 covariance = Mat6::Zero();  // inflated registration covariance, same tangent
  size_t source_points = 0;        // after downsampling
  size_t target_points = 0;        // stored in the map
};

// Throws std::invalid_argument on empty clouds; result.icp.valid is false when too few
// correspondences were found.
RegistrationResult registerClouds(const std::vector<Vec3>& source, const std::vector<Vec3>& target,
                                  const Pose& initial, const PosePrior* prior,
                                  const RegistrationParams& params);

}  // namespace lidar
}  // namespace superodom
