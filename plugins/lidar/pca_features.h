// PCA-based feature extraction (Super Odometry sec. IV-B-a, after Hackel et al. 2016).
//
// For every point the k nearest neighbours within radius r give a covariance whose eigenvalues
// lambda_1 >= lambda_2 >= lambda_3 define sigma_i = sqrt(lambda_i) and the dimensionality
// features
//   sigma_1D = (sigma_1 - sigma_2) / sigma_1   (linearity)
//   sigma_2D = (sigma_2 - sigma_3) / sigma_1   (planarity)
//   sigma_3D =  sigma_3 / sigma_1              (scattering / "curvature")
// The three sum to one, so the largest one labels the point as a line, plane or point feature.
// (The paper prints sigma_3D = sigma_3 / (sigma_1 + sigma_2 + sigma_3); the /sigma_1 form of
// Hackel et al. and Demantke et al. is used here because it makes the labels a partition.)
#pragma once

#include "dynamic_octree_map.h"

#include <Eigen/Core>

#include <vector>

namespace superodom {
namespace lidar {

enum class FeatureType { kPoint = 0, kLine = 1, kPlane = 2, kInvalid = 3 };

const char* featureTypeName(FeatureType t);

struct PcaResult {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();  // lambda_1 >= lambda_2 >= lambda_3 [m^2]
  Eigen::Vector3d principal = Eigen::Vector3d::UnitX();   // eigenvector of lambda_1 (line dir)
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();      // eigenvector of lambda_3 (plane normal)
  double sigma_1d = 0, sigma_2d = 0, sigma_3d = 0;
  int count = 0;
  bool valid = false;  // false with fewer than 3 points or a degenerate (single point) spread
};

// PCA of a set of points (paper eq. for sigma_1D/2D/3D).
PcaResult computePca(const std::vector<Eigen::Vector3d>& points);
// The same over the points of a neighbour list (bit-identical to copying them out first).
PcaResult computePca(const std::vector<Neighbor>& neighbors);
// The same over n neighbours in an array (e.g. one query's slots of a KnnBatch).
PcaResult computePca(const Neighbor* neighbors, size_t n);
// The same from a set's moments (one pass over the points, e.g. DynamicOctreeMap::radiusMoments);
// equal to the two-pass PCA to ~1e-12 relative, not bit for bit.
PcaResult computePcaFromMoments(const PointMoments& moments);

struct PcaFeatureParams {
  int k = 10;             // neighbours per point
  double radius = 1.0;    // neighbourhood sphere [m]
  int min_neighbors = 5;  // fewer -> kInvalid
};

struct Feature {
  Eigen::Vector3d p;  // the point (scan frame) [m]
  FeatureType type = FeatureType::kInvalid;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // line direction or plane normal
  double sigma_1d = 0, sigma_2d = 0, sigma_3d = 0;
};

// Classifies every point of `scan` from its neighbours in `scan_index` (a map built from the
// same scan, or from a denser cloud that contains it: the registration points of a sweep are
// classified among all of its downsampled points). Points with too few neighbours come back as
// kInvalid. The neighbourhoods are found in one DynamicOctreeMap::knnBatch (same results as one
// query per point).
std::vector<Feature> extractPcaFeatures(const std::vector<Eigen::Vector3d>& scan,
                                        const DynamicOctreeMap& scan_index,
                                        const PcaFeatureParams& params);

// The neighbour index of a scan for extractPcaFeatures: every point stored (no density bound).
DynamicOctreeMap makeScanIndex(const std::vector<Eigen::Vector3d>& scan,
                               const PcaFeatureParams& params);

// Convenience overload that indexes the scan itself.
std::vector<Feature> extractPcaFeatures(const std::vector<Eigen::Vector3d>& scan,
                                        const PcaFeatureParams& params);

}  // namespace lidar
}  // namespace superodom
