#include "degeneracy.h"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace superodom {
namespace lidar {

std::string describeDirection(const Vec6& d) {
  const Vec3 t = d.head<3>(), r = d.tail<3>();
  const bool translation = t.norm() >= r.norm();
  const Vec3 v = translation ? t : r;
  int axis = 0;
  v.cwiseAbs().maxCoeff(&axis);
  static const char* kAxes[3] = {"x", "y", "z"};
  return std::string(translation ? "translation along " : "rotation about ") + kAxes[axis];
}

std::string DegeneracyResult::summary() const {
  if (directions.empty()) return "none";
  std::ostringstream s;
  for (size_t i = 0; i < directions.size(); ++i) s << (i ? ", " : "") << directions[i];
  return s.str();
}

DegeneracyResult analyzeDegeneracy(const Mat6& normal_matrix, int residual_rows,
                                   double residual_variance, const DegeneracyParams& params) {
  if (residual_rows < 1 || !(residual_variance > 0) || !normal_matrix.allFinite() ||
      !(params.min_eigenvalue > 0) || !(params.degenerate_variance > 0))
    throw std::invalid_argument(
        "analyzeDegeneracy: need residual_rows >= 1, residual_variance > 0, a finite normal "
        "matrix and positive thresholds (got residual_rows=" +
        std::to_string(residual_rows) + ", residual_variance=" + std::to_string(residual_variance) +
        ")");
  DegeneracyResult out;
  const Mat6 N = 0.5 * (normal_matrix + normal_matrix.transpose());
  const Eigen::SelfAdjointEigenSolver<Mat6> es(N);
  const Vec6 lambda = es.eigenvalues();
  out.eigenvectors = es.eigenvectors();
  out.eigenvalues = lambda / residual_rows;
  Vec6 variance;
  for (int i = 0; i < 6; ++i) {
    if (out.eigenvalues(i) < params.min_eigenvalue) {
      out.degenerate.push_back(i);
      out.directions.push_back(describeDirection(out.eigenvectors.col(i)));
      variance(i) = params.degenerate_variance;
    } else {
      variance(i) = residual_variance / lambda(i);
    }
  }
  out.covariance = out.eigenvectors * variance.asDiagonal() * out.eigenvectors.transpose();
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  return out;
}

}  // namespace lidar
}  // namespace superodom
