// Multi-metric ICP (Super Odometry sec. IV-B-b/c): point-to-point, point-to-line and
// point-to-plane residuals of scan features against the map, each weighted by the quality of
// its correspondence (paper eqs. w1, w2), plus the IMU-predicted pose as a prior, solved by
// Levenberg-Marquardt (Ceres) with a Cauchy robust loss.
//
// The estimated pose is T_M_S (scan frame S into map frame M), perturbed as
// (t + dp_M, R * Exp(dtheta_S)), tangent [dp_M, dtheta_S]. Residuals (paper eq. e_po->po/li/pl),
// with p the scan point, q the map correspondence, v the map line direction, n the map normal:
//   e_po->po = q - (R p + t)            (3)
//   e_po->li = v x (q - (R p + t))      (3)
//   e_po->pl = n^T (q - (R p + t))      (1)
// all of the form A (q - (R p + t)) with A = I, [v]x or n^T.
//
// Convergence (documented contract): one outer iteration finds the correspondences at the
// current pose and solves with them fixed (LM, at most max_solver_iterations iterations; the solve
// stops early once an LM step is shorter than convergence_translation/convergence_rotation). The
// ICP has converged when the solve converged and moved the pose by less than
// reassociation_translation [m] and reassociation_rotation [rad] since the correspondences were
// found (re-finding them there gives nearly the same planes, lines and points: the map is sampled
// at 0.1 m and its planes are fitted over ~0.3-0.5 m, so a shift of a few cm keeps each point on
// the same surface patch; FAST-LIO/Faster-LIO likewise re-search only after large updates), or when
// an outer step moves the pose by less than convergence_translation/convergence_rotation; else the
// correspondences are re-found, at most max_iterations times. The covariance reuses the last
// correspondences unless the final pose is farther than the re-association thresholds from where
// they were found.
//
// All geometric residuals are one Ceres cost function (MultiMetricBatchCost) with the Cauchy loss
// folded into the residual, so one LM iteration is one tight loop over the correspondences with
// one Exp/J_r evaluation instead of thousands of residual blocks.
#pragma once

#include "dynamic_octree_map.h"
#include "pca_features.h"
#include "se3.h"

#include <ceres/sized_cost_function.h>

#include <array>
#include <vector>

namespace superodom {
namespace lidar {

struct IcpParams {
  int max_iterations = 12;                   // outer (re-association) iterations
  int max_solver_iterations = 10;            // LM iterations per outer iteration
  double max_correspondence_distance = 1.0;  // [m] search radius in the map
  int map_neighbors = 8;                     // k of the map k-NN per feature
  double point_sigma = 0.05;                 // residual whitening in the solve [m]
  double robust_scale = 0.1;                 // Cauchy scale [m]
  double d_max = 0.08;        // eq. w2: max RMS distance of map neighbours to line/plane [m]
  double sigma_3d_max = 1.0;  // eq. w1: sigma_3Dmax; w = min(1, sigma_3D / sigma_3Dmax)
  double min_weight = 0.05;   // correspondences with w below this are dropped
  double convergence_translation = 1e-4;  // [m]
  double convergence_rotation = 1e-4;     // [rad]
  // A converged solve that moved the pose less than this since the correspondences were found
  // ends the ICP (no re-association).
  // 5 cm / 0.29 deg: a 0.1 s IMU prediction (errors of ~2 cm / 0.2 deg) then needs one
  // association; on 3 seeds x 6 scenarios the ATE is within the seed-to-seed spread of
  // 0.02 / 0.002 (plugins/lidar/README.md).
  double reassociation_translation = 0.05;  // [m]
  double reassociation_rotation = 0.005;    // [rad]
  int min_correspondences = 30;             // fewer -> result.valid = false
  double min_residual_sigma = 0.01;         // floor of the residual std used in the covariance [m]
  bool use_point = true, use_line = true, use_plane = true;
  // Map lines within asin(ring_arc_sin) of the cone the scan point's ring sweeps are ring arcs,
  // not edges, and are not matched (0.5 = 30 deg).
  double ring_arc_sin = 0.5;
  double ring_arc_radius = 1.5;  // [m] neighbourhood searched for the surface under a ring arc
};

// Pose prior on T_M_S with covariance over [dp_M, dtheta_S] (e.g. the IMU prediction).
struct PosePrior {
  Pose T;
  Mat6 covariance = Mat6::Identity();
};

struct Correspondence {
  FeatureType type;
  Vec3 p;          // scan point (S) [m]
  Vec3 q;          // map point: mean of the neighbours or nearest neighbour (M) [m]
  Vec3 direction;  // map line direction v or plane normal n
  double weight;   // w of eqs. w1/w2, in (0, 1]
};

struct IcpResult {
  bool valid = false;  // enough correspondences for a 6-DoF solution
  bool converged = false;
  int iterations = 0;
  Pose T;                                             // T_M_S
  std::array<int, 3> num_correspondences{{0, 0, 0}};  // point, line, plane
  // Normal matrix sum(rho' J^T J) of the geometric terms only (no prior), tangent [dp_M,
  // dtheta_S], J of the unwhitened weighted residuals [m]; its inverse times residual_variance
  // is the registration covariance.
  Mat6 normal_matrix = Mat6::Zero();
  int residual_dimension = 0;    // rows summed into normal_matrix
  double residual_variance = 0;  // sigma_hat^2 [m^2], floored by min_residual_sigma^2
  double rmse = 0;               // RMS of the weighted geometric residuals [m]
};

// Finds the correspondence of every feature (transformed by T_M_S) in the map, with weights.
// Features of type kInvalid are skipped.
std::vector<Correspondence> findCorrespondences(const std::vector<Feature>& features,
                                                const DynamicOctreeMap& map, const Pose& T_M_S,
                                                const IcpParams& params);

// Registers scan features to the map starting at `initial`; `prior` may be null.
IcpResult registerScan(const std::vector<Feature>& features, const DynamicOctreeMap& map,
                       const Pose& initial, const PosePrior* prior, const IcpParams& params);

// Residual r = scale * A (q - (R0 Exp(dtheta) p + t0 + dp)) over the increment
// x = [dp, dtheta] around T0 (analytic Jacobian; N = 1 for planes, 3 for lines and points).
template <int N>
class MultiMetricCost : public ceres::SizedCostFunction<N, 6> {
 public:
  using MatA = Eigen::Matrix<double, N, 3>;
  MultiMetricCost(const Pose& T0, const Vec3& p, const Vec3& q, const MatA& A, double scale)
      : T0_(T0), p_(p), q_(q), A_(scale * A) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const Eigen::Map<const Vec6> x(parameters[0]);
    const Vec3 dtheta = x.tail<3>();
    const Mat3 R = T0_.R * expSO3(dtheta);
    Eigen::Map<Eigen::Matrix<double, N, 1>> r(residuals);
    r = A_ * (q_ - (R * p_ + T0_.t + x.head<3>()));
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, N, 6, Eigen::RowMajor>> J(jacobians[0]);
      // d(R p)/d dtheta = -R [p]x J_r(dtheta) (Forster eq. 8 applied to Exp(dtheta + d)).
      J.template leftCols<3>() = -A_;
      J.template rightCols<3>() = A_ * R * skew(p_) * rightJacobianSO3(dtheta);
    }
    return true;
  }

 private:
  Pose T0_;
  Vec3 p_, q_;
  MatA A_;
};

// All geometric residuals of one association in one cost function over x = [dp, dtheta] around
// T0. Correspondence i contributes n_i = 1 (plane) or 3 (line, point) rows
//   e_i = s_i A_i (q_i - (R0 Exp(dtheta) p_i + t0 + dp)),  s_i = w_i / point_sigma,
// and the Cauchy loss rho(u) = c^2 log(1 + u / c^2) of u = |e_i|^2 is folded into the residual,
//   r_i = g(u) e_i  with  g(u) = sqrt(rho(u) / u),
// so |r_i|^2 = rho(|e_i|^2) and Ceres minimises exactly sum_i rho(|e_i|^2) (the same objective as
// one residual block with a CauchyLoss per correspondence). Analytic Jacobian:
//   dr_i/dx = g (I + 2 (g'/g) e_i e_i^T) de_i/dx, de_i/dx = s_i A_i [-I, R [p_i]x J_r(dtheta)]
// (Forster eq. 8 for d Exp). `loss_scale` c is in whitened units (robust_scale / point_sigma);
// c <= 0 disables the loss (r_i = e_i).
class MultiMetricBatchCost : public ceres::CostFunction {
 public:
  MultiMetricBatchCost(const Pose& T0, const std::vector<Correspondence>& correspondences,
                       double point_sigma, double loss_scale);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  struct Row {
    Mat3 A;  // s_i A_i, padded with zero rows for a plane
    Vec3 p, q;
    int n;
  };
  Pose T0_;
  std::vector<Row> rows_;
  double c2_;  // c^2, or <= 0 without loss
};

// Prior residual r = L [t(x) - t_p; Log(R_p^T R(x))], L^T L = Sigma^-1, with
// t(x) = t0 + dp and R(x) = R0 Exp(dtheta) (analytic Jacobian via J_r and J_r^-1).
class PosePriorCost : public ceres::SizedCostFunction<6, 6> {
 public:
  PosePriorCost(const Pose& T0, const PosePrior& prior);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Pose T0_, Tp_;
  Mat6 sqrt_information_;
};

}  // namespace lidar
}  // namespace superodom
