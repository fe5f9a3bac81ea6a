#include "cloud_registration.h"

#include "scan_preprocessing.h"

#include <stdexcept>

namespace superodom {
namespace lidar {

RegistrationResult registerClouds(const std::vector<Vec3>& source, const std::vector<Vec3>& target,
                                  const Pose& initial, const PosePrior* prior,
                                  const RegistrationParams& params) {
  if (source.empty() || target.empty())
    throw std::invalid_argument(std::string("registerClouds: the ") +
                                (source.empty() ? "source" : "target") + " cloud is empty");
  RegistrationResult out;
  DynamicOctreeMap map(params.map);
  out.target_points = map.insert(target);
  const auto src = voxelDownsample(source, params.source_voxel_size, params.source_max_points);
  out.source_points = src.size();
  const auto features = extractPcaFeatures(src, params.features);
  out.icp = registerScan(features, map, initial, prior, params.icp);
  if (out.icp.valid) {
    out.degeneracy = analyzeDegeneracy(out.icp.normal_matrix, out.icp.residual_dimension,
                                       out.icp.residual_variance, params.degeneracy);
    out.covariance = out.degeneracy.covariance;
  }
  return out;
}

}  // namespace lidar
}  // namespace superodom
