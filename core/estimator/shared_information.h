// Cross-source information: a factor of one plugin that shares information with another
// plugin's factors over the same interval (the VIO's LiDAR depth priors and its window seeded by
// host predictions that already contain the LIO), discounted before it enters the graph, which
// would otherwise count the shared part twice. Off unless a deployment names the reference
// plugin (`weighting.shared_information`, docs/deployment.md).
//
// Tangent of a relative pose T_B0_B1 = (R, t), as in the ABI and RelativePoseFactor:
// [dp_B0, dtheta] with t' = t + dp (dp in B0) and R' = R Exp(dtheta) (right perturbation).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace superodom {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct RelativePoseEstimate {
  Eigen::Vector3d t = Eigen::Vector3d::Zero();            // [m] translation of B1 in B0
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // R_B0_B1
  Matrix6d covariance = Matrix6d::Identity();             // over [dp_B0, dtheta]
};

// T_ac = T_ab T_bc, covariance to first order with the two treated as independent:
//   dp_ac = dp_ab - R_ab [t_bc]x dtheta_ab + R_ab dp_bc,  dtheta_ac = R_bc^T dtheta_ab + dtheta_bc
// i.e. Sigma_ac = J_ab Sigma_ab J_ab^T + J_bc Sigma_bc J_bc^T with the Jacobians below.
RelativePoseEstimate composeRelativePoses(const RelativePoseEstimate& ab,
                                          const RelativePoseEstimate& bc);
void composeJacobians(const RelativePoseEstimate& ab, const RelativePoseEstimate& bc,
                      Matrix6d* J_ab, Matrix6d* J_bc);

enum class SharedInformationRule {
  // Ellipsoidal intersection (Sijs & Lazar, "State fusion with unknown correlation: Ellipsoidal
  // intersection", Automatica 48(8), 2012): in the basis where both informations are diagonal,
  // the fused information is the larger of the two per direction, i.e. the smaller one is taken
  // to be shared (their "mutual information" Gamma^-1). The factor then adds only its excess.
  kEllipsoidalIntersection,
  // Covariance intersection (Julier & Uhlmann, ACC 1997): fused information
  // w Omega_ref + (1 - w) Omega_factor with w in [0, 1] maximising its determinant; consistent for
  // any cross-correlation. The factor adds fused - Omega_ref, which is (1 - w) times the
  // ellipsoidal-intersection excess (negative directions clipped, below).
  kCovarianceIntersection,
};

struct SharedInformationResult {
  Matrix6d covariance;       // of the factor as it enters the graph
  double omega = 0.0;        // CI weight of the reference (0 for the ellipsoidal rule)
  double kept_logdet = 0.0;  // log det(Omega_out) - log det(Omega_in), <= 0 [nats x 2]
};

// The factor's information Omega_f = Sigma_f^-1 against the reference's Omega_r = Sigma_r^-1
// over the same interval. With Sigma_r = L L^T and L^T Omega_f L = U diag(lambda) U^T (lambda:
// factor-to-reference information ratios per direction),
//   Omega_out = L^-T U diag(g(lambda)) U^T L^-1,  g = max(c (lambda - 1), min(lambda, 1e-4)),
// c = 1 (ellipsoidal) or 1 - w (CI). Where the reference holds more information than the
// factor (lambda <= 1) the factor keeps 1e-4 of the reference's (or its own, if less), i.e.
// none, but a bounded condition number (the graph needs an SPD covariance); where the reference
// is blind (a LiDAR corridor's axis, lambda >> 1) it keeps almost all of it. Omega_out <=
// Omega_f in the Loewner order. Both inputs must be SPD.
SharedInformationResult discountSharedInformation(const Matrix6d& factor_cov,
                                                  const Matrix6d& reference_cov,
                                                  SharedInformationRule rule);

}  // namespace superodom
