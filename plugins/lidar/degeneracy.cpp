#include "degeneracy.h"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace superodom {
namespace lidar {

namespace {
// A degenerate eigenvector whose rotation part is below this fraction of its translation part
// [rad per m] (or the reverse) is a pure translation (rotation) tilted by noise in the normals.
// Corridor scans: ~0.002; the stairwell's weak direction is a genuine screw, ~0.4.
constexpr double kPureBlockRatio = 0.05;
}  // namespace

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
  // Degenerate directions, each snapped to a pure translation or a pure rotation when one block
  // dominates. In mixed units [m, rad] the weakest eigenvector of a noisy N is never exactly
  // "translation along the corridor": noise in the normals tilts it by a few 1e-4 rad/m towards
  // pitch, z, ... Inflating along that tilted vector would leave the factor asserting
  // "pitch - 3e-4 * x" and inflate y, z, pitch to decimetres and degrees, so the unobservable
  // x velocity would steer the tilt (simulated corridor: 0.1 deg of pitch in a second).
  std::vector<Vec6> raw;
  bool snapped = false;
  for (int i = 0; i < 6; ++i) {
    if (out.eigenvalues(i) >= params.min_eigenvalue) continue;
    const Vec6 v = out.eigenvectors.col(i);
    out.degenerate.push_back(i);
    out.directions.push_back(describeDirection(v));
    const double nt = v.head<3>().norm(), nr = v.tail<3>().norm();
    Vec6 e = v;
    if (nr < kPureBlockRatio * nt) e.tail<3>().setZero();
    if (nt < kPureBlockRatio * nr) e.head<3>().setZero();
    snapped = snapped || e != v;
    raw.push_back(e);
  }
  // Orthonormal basis Q = [E O]: E spans the degenerate directions (Gram-Schmidt; two weak
  // eigenvectors can snap to nearly the same direction), O the rest.
  std::vector<Vec6> basis;
  for (Vec6 e : raw) {
    for (const Vec6& b : basis) e -= b.dot(e) * b;
    if (e.norm() > 0.1) basis.push_back(e.normalized());
  }
  const int kept = static_cast<int>(basis.size());
  if (!snapped) {
    // Every degenerate direction is an eigenvector: the eigenbasis already separates it (the
    // Schur complement below would give the same matrix), so set its variance there.
    Vec6 variance;
    for (int i = 0; i < 6; ++i) {
      variance(i) = out.eigenvalues(i) < params.min_eigenvalue ? params.degenerate_variance
                                                                : residual_variance / lambda(i);
    }
    out.covariance = out.eigenvectors * variance.asDiagonal() * out.eigenvectors.transpose();
    out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
    return out;
  }
  // A snapped direction keeps ~all of its unit norm through Gram-Schmidt, so kept >= 1 here.
  Eigen::Matrix<double, 6, Eigen::Dynamic> E(6, kept);
  for (int j = 0; j < kept; ++j) E.col(j) = basis[static_cast<size_t>(j)];
  const Mat6 Q = Eigen::HouseholderQR<Eigen::Matrix<double, 6, Eigen::Dynamic>>(E).householderQ() *
                 Mat6::Identity();
  const int o = 6 - kept;
  // Information Lambda = N / sigma_hat^2 in the basis Q. The factor keeps no information along E;
  // along O it keeps the marginal information with E unknown (Schur complement), so
  //   Sigma = Q blockdiag(degenerate_variance I, (L_OO - L_OE L_EE^+ L_EO)^-1) Q^T,
  // which is exactly the marginal covariance of the O directions, with no correlation to E.
  const Mat6 L = Q.transpose() * N * Q / residual_variance;
  const Eigen::MatrixXd Leo = L.topRightCorner(kept, o);
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(L.topLeftCorner(kept, kept));
  Eigen::MatrixXd S = L.bottomRightCorner(o, o) - Leo.transpose() * cod.pseudoInverse() * Leo;
  S = 0.5 * (S + S.transpose());
  // S is the information of directions whose eigenvalues passed the threshold: invert in its
  // own eigenbasis, with any residual weak direction (numerical) at degenerate_variance too.
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ss(S);
  Eigen::VectorXd var(o);
  for (int i = 0; i < o; ++i) {
    const double li = ss.eigenvalues()(i);
    var(i) = li > params.min_eigenvalue * residual_rows / residual_variance
                 ? 1.0 / li
                 : params.degenerate_variance;
  }
  Mat6 C = Mat6::Zero();
  C.topLeftCorner(kept, kept).setIdentity();
  C.topLeftCorner(kept, kept) *= params.degenerate_variance;
  C.bottomRightCorner(o, o) = ss.eigenvectors() * var.asDiagonal() * ss.eigenvectors().transpose();
  out.covariance = Q * C * Q.transpose();
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  return out;
}

}  // namespace lidar
}  // namespace superodom
