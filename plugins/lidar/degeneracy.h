// Degeneracy of the scan matching (after Zhang, Kaess & Singh 2016, "On Degeneracy of
// Optimization-based State Estimation Problems"), turned into an honest covariance.
//
// The normal matrix N = sum(rho' J^T J) of the geometric ICP terms (no prior) is eigen-decomposed
// in the output tangent [dp(3), dtheta(3)]. An eigen-direction is degenerate when its eigenvalue
// per residual row, lambda_i / m, is below min_eigenvalue: the LiDAR constrains that direction
// with less than that fraction of a unit-normal residual per row. The covariance is
//   Sigma = sigma_hat^2 * V diag(1/lambda_i) V^T
// with the degenerate directions' variance set to degenerate_variance instead (inflated, never
// just flagged), so the IMU-centric graph leans on the other sensors exactly along those
// directions. A degenerate eigenvector that is a pure translation (or rotation) tilted by noise
// is snapped to that pure direction first; the factor then keeps no information along it and,
// for everything else, the marginal information with it unknown (a Schur complement).
#pragma once

#include "se3.h"

#include <string>
#include <vector>

namespace superodom {
namespace lidar {

struct DegeneracyParams {
  double min_eigenvalue = 0.025;     // threshold on lambda_i / m (m = residual rows)
  double degenerate_variance = 1e2;  // variance along a degenerate direction [m^2 or rad^2]
};

struct DegeneracyResult {
  Vec6 eigenvalues = Vec6::Zero();  // of N / m, ascending
  Mat6 eigenvectors = Mat6::Identity();
  std::vector<int> degenerate;          // columns of eigenvectors that are degenerate
  std::vector<std::string> directions;  // e.g. "translation along x", one per degenerate column
  Mat6 covariance = Mat6::Identity();   // inflated covariance over [dp, dtheta]
  bool isDegenerate() const { return !degenerate.empty(); }
  std::string summary() const;  // "none" or "translation along x, rotation about z"
};

// normal_matrix: N over [dp, dtheta]; residual_rows: m; residual_variance: sigma_hat^2 [m^2].
DegeneracyResult analyzeDegeneracy(const Mat6& normal_matrix, int residual_rows,
                                   double residual_variance, const DegeneracyParams& params);

// Body-frame words for a unit 6-vector direction [dp, dtheta]: the dominant block and axis.
std::string describeDirection(const Vec6& direction);

}  // namespace lidar
}  // namespace superodom
