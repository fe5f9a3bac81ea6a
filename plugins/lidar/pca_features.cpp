#include "pca_features.h"

#include "dynamic_octree_map.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace superodom {
namespace lidar {

const char* featureTypeName(FeatureType t) {
  switch (t) {
    case FeatureType::kPoint:
      return "point";
    case FeatureType::kLine:
      return "line";
    case FeatureType::kPlane:
      return "plane";
    default:
      return "invalid";
  }
}

namespace {

// Eigen-analysis of a centred covariance C [m^2] (paper eq. for sigma_1D/2D/3D), into r.
void shapeFromCovariance(const Eigen::Matrix3d& C, PcaResult* r) {
  // Closed-form 3x3 eigen-decomposition (ascending eigenvalues): several times cheaper than the
  // iterative QR solver, and C is centred and scaled by the spread, which keeps it accurate.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(C);
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
  r->eigenvalues = Eigen::Vector3d(ev(2), ev(1), ev(0));
  r->principal = es.eigenvectors().col(2);
  r->normal = es.eigenvectors().col(0);
  const double s1 = std::sqrt(r->eigenvalues(0)), s2 = std::sqrt(r->eigenvalues(1)),
               s3 = std::sqrt(r->eigenvalues(2));
  if (!(s1 > 1e-9)) return;  // all points coincide: no shape
  r->sigma_1d = (s1 - s2) / s1;
  r->sigma_2d = (s2 - s3) / s1;
  r->sigma_3d = s3 / s1;
  r->valid = true;
}

// The two-pass PCA over points given by an accessor (the same arithmetic, in the same order, for
// a point list and for a neighbour list, so both give bit-identical results).
template <class PointAt>
PcaResult pcaOf(size_t n, const PointAt& point) {
  PcaResult r;
  r.count = static_cast<int>(n);
  if (n < 3) return r;
  for (size_t i = 0; i < n; ++i) r.mean += point(i);
  r.mean /= static_cast<double>(n);
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = point(i) - r.mean;
    C += d * d.transpose();
  }
  C /= static_cast<double>(n);
  shapeFromCovariance(C, &r);
  return r;
}

}  // namespace

PcaResult computePca(const std::vector<Eigen::Vector3d>& points) {
  return pcaOf(points.size(), [&points](size_t i) -> const Eigen::Vector3d& { return points[i]; });
}

PcaResult computePcaFromMoments(const PointMoments& m) {
  PcaResult r;
  r.count = static_cast<int>(m.count);
  if (m.count < 3) return r;
  const double n = static_cast<double>(m.count);
  const Eigen::Vector3d d_mean = m.sum / n;  // mean offset from the origin [m]
  r.mean = m.origin + d_mean;
  // C = E[d d^T] - E[d] E[d]^T: offsets from a point inside the set (|d| ~ the radius, 1-2 m)
  // keep the cancellation at ~1e-16 m^2, far below the smallest eigenvalues that matter
  // (a plane's lambda_3 ~ 1e-4 m^2 at 1 cm noise).
  const Eigen::Matrix3d C = m.outer / n - d_mean * d_mean.transpose();
  shapeFromCovariance(C, &r);
  return r;
}

PcaResult computePca(const std::vector<Neighbor>& neighbors) {
  return computePca(neighbors.data(), neighbors.size());
}

PcaResult computePca(const Neighbor* neighbors, size_t n) {
  return pcaOf(n, [neighbors](size_t i) -> const Eigen::Vector3d& { return neighbors[i].point; });
}

std::vector<Feature> extractPcaFeatures(const std::vector<Eigen::Vector3d>& scan,
                                        const DynamicOctreeMap& scan_index,
                                        const PcaFeatureParams& params) {
  if (params.k < 3 || !(params.radius > 0.0) || params.min_neighbors < 3 ||
      params.min_neighbors > params.k)
    throw std::invalid_argument(
        "extractPcaFeatures: need k >= min_neighbors >= 3 and radius > 0 (got k=" +
        std::to_string(params.k) + ", min_neighbors=" + std::to_string(params.min_neighbors) + ")");
  std::vector<Feature> out(scan.size());
  // One batch: answered in spatial order, results per point (identical to knn() per point).
  thread_local KnnBatch found;
  scan_index.knnBatch(scan, params.k, params.radius, &found);
  for (size_t i = 0; i < scan.size(); ++i) {
    Feature& f = out[i];
    f.p = scan[i];
    if (static_cast<int>(found.size(i)) < params.min_neighbors) continue;
    const PcaResult pca = computePca(found.begin(i), found.size(i));
    if (!pca.valid) continue;
    f.sigma_1d = pca.sigma_1d;
    f.sigma_2d = pca.sigma_2d;
    f.sigma_3d = pca.sigma_3d;
    if (pca.sigma_1d >= pca.sigma_2d && pca.sigma_1d >= pca.sigma_3d) {
      f.type = FeatureType::kLine;
      f.direction = pca.principal;
    } else if (pca.sigma_2d >= pca.sigma_3d) {
      f.type = FeatureType::kPlane;
      f.direction = pca.normal;
    } else {
      f.type = FeatureType::kPoint;
    }
  }
  return out;
}

DynamicOctreeMap makeScanIndex(const std::vector<Eigen::Vector3d>& scan,
                               const PcaFeatureParams& params) {
  DynamicOctreeMapParams mp;
  mp.min_point_spacing = 0.0;  // index every point of the scan
  mp.voxel_size = std::max(1.0, 2.0 * params.radius);
  mp.max_points_per_voxel = 1 << 30;
  DynamicOctreeMap index(mp);
  index.insert(scan);
  return index;
}

std::vector<Feature> extractPcaFeatures(const std::vector<Eigen::Vector3d>& scan,
                                        const PcaFeatureParams& params) {
  return extractPcaFeatures(scan, makeScanIndex(scan, params), params);
}

}  // namespace lidar
}  // namespace superodom
