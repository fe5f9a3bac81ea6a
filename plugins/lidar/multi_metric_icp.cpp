#include "multi_metric_icp.h"

#include <ceres/iteration_callback.h>
#include <ceres/problem.h>
#include <ceres/solver.h>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

namespace superodom {
namespace lidar {

namespace {

void checkParams(const IcpParams& p) {
  if (p.max_iterations < 1 || p.max_solver_iterations < 1 || !(p.max_correspondence_distance > 0) ||
      p.map_neighbors < 3 || !(p.point_sigma > 0) || !(p.robust_scale > 0) || !(p.d_max > 0) ||
      !(p.sigma_3d_max > 0) || !(p.min_residual_sigma > 0) || p.min_correspondences < 6 ||
      !(p.convergence_translation > 0) || !(p.convergence_rotation > 0) ||
      !(p.reassociation_translation >= 0) || !(p.reassociation_rotation >= 0))
    throw std::invalid_argument(
        "registerScan: invalid IcpParams (iterations >= 1, map_neighbors >= 3, "
        "min_correspondences >= 6, distances/sigmas/tolerances > 0, re-association >= 0)");
}

// The residual's A matrix of the file comment, padded to 3 rows (a plane uses row 0 only).
Mat3 metricMatrix(const Correspondence& c) {
  switch (c.type) {
    case FeatureType::kPlane: {
      Mat3 A = Mat3::Zero();
      A.row(0) = c.direction.transpose();
      return A;
    }
    case FeatureType::kLine:
      return skew(c.direction);
    default:
      return Mat3::Identity();
  }
}

int residualDim(FeatureType t) { return t == FeatureType::kPlane ? 1 : 3; }

// True when direction v_S (scan frame) lies within asin(max_sin) of the cone of constant
// elevation through the scan point p_S, whose normal is the elevation direction e_el.
bool isRingArc(const Vec3& p, const Vec3& v_S, double max_sin) {
  const double rho = std::hypot(p.x(), p.y()), range = p.norm();
  if (!(rho > 1e-6)) return false;
  const Vec3 e_el(-p.x() * p.z() / (rho * range), -p.y() * p.z() / (rho * range), rho / range);
  return std::abs(v_S.dot(e_el)) < max_sin;
}

}  // namespace

std::vector<Correspondence> findCorrespondences(const std::vector<Feature>& features,
                                                const DynamicOctreeMap& map, const Pose& T_M_S,
                                                const IcpParams& params) {
  std::vector<Correspondence> out;
  out.reserve(features.size());
  const double dmax2 = params.d_max * params.d_max;
  // The map queries run as batches (DynamicOctreeMap::knnBatch / radiusMomentsBatch answer them
  // in spatial order, with the same results as one query per feature), in three phases that keep
  // the features' order in `out`: (1) the k-NN of every feature in the map, (2) the local shape
  // of each neighbourhood and the ring-arc test, (3) the wide moments of the ring arcs, then the
  // correspondences. Buffers are per thread: a pass allocates nothing once they have grown.
  thread_local std::vector<Vec3> point_queries, shape_queries, arc_queries;
  thread_local std::vector<uint32_t> point_feature, shape_feature;
  thread_local KnnBatch point_nn, shape_nn;
  thread_local std::vector<PcaResult> shape_pca;
  thread_local std::vector<int> shape_arc;  // index into arc_queries, -1: no ring arc, -2: drop
  thread_local std::vector<PointMoments> arc_moments;
  point_queries.clear();
  shape_queries.clear();
  arc_queries.clear();
  point_feature.clear();
  shape_feature.clear();
  for (size_t i = 0; i < features.size(); ++i) {
    const Feature& f = features[i];
    if (f.type == FeatureType::kInvalid) continue;
    if (f.type == FeatureType::kPoint && !params.use_point) continue;
    if (f.type == FeatureType::kPoint) {
      point_queries.push_back(T_M_S * f.p);
      point_feature.push_back(static_cast<uint32_t>(i));
    } else {
      shape_queries.push_back(T_M_S * f.p);
      shape_feature.push_back(static_cast<uint32_t>(i));
    }
  }
  map.knnBatch(point_queries, 1, params.max_correspondence_distance, &point_nn);
  map.knnBatch(shape_queries, params.map_neighbors, params.max_correspondence_distance, &shape_nn);
  // Eq. w2: w = 1 - sum_i (p_i - p_bar)^T A (p_i - p_bar) / (k d_max^2). With the PCA of the
  // map neighbours the sum over k equals k * lambda_3 for a plane (A = n n^T) and
  // k * (lambda_2 + lambda_3) for a line (A = I - v v^T). d_max is squared so that the ratio
  // is dimensionless (the paper leaves d_max's unit open).
  // The metric follows the map's local shape: a 16-ring scan's own neighbourhoods on the
  // ground are often single ring arcs (classified "line"), and a plane fitted to collinear map
  // points has an arbitrary normal that would drag the scan onto the previous rings. So a
  // line/plane feature is matched point-to-plane where the map is planar, point-to-line where
  // it is linear, and not at all where it is scattered.
  shape_pca.resize(shape_queries.size());
  shape_arc.assign(shape_queries.size(), -2);
  for (size_t j = 0; j < shape_queries.size(); ++j) {
    if (static_cast<int>(shape_nn.size(j)) < params.map_neighbors) continue;
    const PcaResult& pca = shape_pca[j] = computePca(shape_nn.begin(j), shape_nn.size(j));
    if (!pca.valid) continue;
    shape_arc[j] = -1;
    // A map "line" lying in the cone that the scan point's ring sweeps (a curve of constant
    // elevation seen from the sensor) is a ring arc on a surface, not an edge: its
    // point-to-line residual measures where the rings happened to hit, not a misalignment (a
    // 0.1 deg pitch moves a ring on the ground at 30 m by ~1 m, on a wall at 45 m by 8 cm),
    // and pulls the scan onto the previous sweeps' rings. The surface is found in a wider
    // neighbourhood that reaches the adjacent rings; it is matched point-to-plane if planar,
    // else not at all. Only the wide set's mean and covariance are needed: moments accumulated
    // in the search (hundreds of points, never written out).
    if (pca.sigma_1d > pca.sigma_2d && pca.sigma_1d >= pca.sigma_3d &&
        isRingArc(features[shape_feature[j]].p, T_M_S.R.transpose() * pca.principal,
                  params.ring_arc_sin)) {
      shape_arc[j] = static_cast<int>(arc_queries.size());
      arc_queries.push_back(shape_queries[j]);
    }
  }
  map.radiusMomentsBatch(arc_queries, params.ring_arc_radius, &arc_moments);
  // Correspondences in feature order (point and shape features interleaved as they come).
  size_t ip = 0, js = 0;
  for (size_t i = 0; i < features.size(); ++i) {
    if (ip < point_feature.size() && point_feature[ip] == i) {
      const size_t n = point_nn.size(ip);
      const Vec3 nearest = n > 0 ? point_nn.begin(ip)[0].point : Vec3::Zero();
      ++ip;
      if (n == 0) continue;
      const Feature& f = features[i];
      // Eq. w1: w = sigma_3D / sigma_3Dmax (clamped to 1).
      const double w = std::min(1.0, f.sigma_3d / params.sigma_3d_max);
      if (w < params.min_weight) continue;
      out.push_back({FeatureType::kPoint, f.p, nearest, Vec3::UnitZ(), w});
      continue;
    }
    if (js >= shape_feature.size() || shape_feature[js] != i) continue;
    const size_t j = js++;
    if (shape_arc[j] == -2) continue;
    PcaResult pca = shape_pca[j];
    if (shape_arc[j] >= 0) {
      const PointMoments& wide = arc_moments[shape_arc[j]];
      if (static_cast<int>(wide.count) <= params.map_neighbors) continue;
      pca = computePcaFromMoments(wide);
      if (!pca.valid || !(pca.sigma_2d >= pca.sigma_1d && pca.sigma_2d >= pca.sigma_3d)) continue;
    }
    const Vec3& pm = shape_queries[j];
    Correspondence c;
    c.p = features[i].p;
    c.q = pca.mean;
    if (pca.sigma_2d >= pca.sigma_1d && pca.sigma_2d >= pca.sigma_3d && params.use_plane) {
      c.type = FeatureType::kPlane;
      c.direction = pca.normal;
      c.weight = 1.0 - pca.eigenvalues(2) / dmax2;
      if (std::abs(c.direction.dot(c.q - pm)) > params.max_correspondence_distance) continue;
    } else if (pca.sigma_1d > pca.sigma_2d && pca.sigma_1d >= pca.sigma_3d && params.use_line) {
      c.type = FeatureType::kLine;
      c.direction = pca.principal;
      c.weight = 1.0 - (pca.eigenvalues(1) + pca.eigenvalues(2)) / dmax2;
    } else {
      continue;
    }
    if (!(c.weight >= params.min_weight)) continue;
    out.push_back(c);
  }
  return out;
}

PosePriorCost::PosePriorCost(const Pose& T0, const PosePrior& prior) : T0_(T0), Tp_(prior.T) {
  const Mat6 sym = 0.5 * (prior.covariance + prior.covariance.transpose());
  const Eigen::LLT<Mat6> llt(sym);
  if (llt.info() != Eigen::Success || !sym.allFinite())
    throw std::invalid_argument(
        "PosePriorCost: prior covariance is not symmetric positive-definite");
  // Sigma = L L^T  =>  Sigma^-1 = L^-T L^-1, so the whitening is W = L^-1 (W^T W = Sigma^-1).
  sqrt_information_ = llt.matrixL().solve(Mat6::Identity());
}

bool PosePriorCost::Evaluate(double const* const* parameters, double* residuals,
                             double** jacobians) const {
  const Eigen::Map<const Vec6> x(parameters[0]);
  const Vec3 dtheta = x.tail<3>();
  const Mat3 R = T0_.R * expSO3(dtheta);
  Vec6 e;
  e.head<3>() = T0_.t + x.head<3>() - Tp_.t;
  const Vec3 phi = logSO3(Tp_.R.transpose() * R);
  e.tail<3>() = phi;
  Eigen::Map<Vec6> r(residuals);
  r = sqrt_information_ * e;
  if (jacobians && jacobians[0]) {
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> J(jacobians[0]);
    Mat6 De = Mat6::Zero();
    De.topLeftCorner<3, 3>().setIdentity();
    // Log(Rp^T R0 Exp(dtheta + d)) ~ phi + J_r^-1(phi) J_r(dtheta) d.
    De.bottomRightCorner<3, 3>() = rightJacobianInvSO3(phi) * rightJacobianSO3(dtheta);
    J = sqrt_information_ * De;
  }
  return true;
}

MultiMetricBatchCost::MultiMetricBatchCost(const Pose& T0,
                                           const std::vector<Correspondence>& correspondences,
                                           double point_sigma, double loss_scale)
    : T0_(T0), c2_(loss_scale > 0 ? loss_scale * loss_scale : 0.0) {
  if (correspondences.empty() || !(point_sigma > 0))
    throw std::invalid_argument(
        "MultiMetricBatchCost: need correspondences and point_sigma > 0 (got " +
        std::to_string(correspondences.size()) + ", " + std::to_string(point_sigma) + ")");
  rows_.reserve(correspondences.size());
  int m = 0;
  for (const auto& c : correspondences) {
    // The paper's ||W_l e||^2: the residual is multiplied by its quality w, whitened by sigma.
    rows_.push_back({(c.weight / point_sigma) * metricMatrix(c), c.p, c.q, residualDim(c.type)});
    m += rows_.back().n;
  }
  set_num_residuals(m);
  mutable_parameter_block_sizes()->push_back(6);
}

bool MultiMetricBatchCost::Evaluate(double const* const* parameters, double* residuals,
                                    double** jacobians) const {
  const Eigen::Map<const Vec6> x(parameters[0]);
  const Vec3 dtheta = x.tail<3>();
  const Mat3 R = T0_.R * expSO3(dtheta);
  const Vec3 t = T0_.t + x.head<3>();
  double* J = (jacobians && jacobians[0]) ? jacobians[0] : nullptr;
  // d(R p)/d dtheta = -R [p]x J_r(dtheta) = -[R p]x R J_r(dtheta): R J_r once per evaluation.
  const Mat3 RJr = J ? Mat3(R * rightJacobianSO3(dtheta)) : Mat3::Zero();
  double* r = residuals;
  for (const Row& row : rows_) {
    const Vec3 Rp = R * row.p;
    const Vec3 e = row.A * (row.q - Rp - t);  // rows beyond n are zero (plane)
    const int n = row.n;
    // Cauchy folded into the residual: with v = u / c^2 and h(v) = log(1 + v) / v = rho / u,
    // g = sqrt(h) and k = 2 g'(u) / g = h'(v) / (h c^2). Series below v = 1e-3 (error < 1e-12).
    double g = 1.0, k = 0.0;
    if (c2_ > 0) {
      const double v = e.squaredNorm() / c2_;
      double h, dh;
      if (v < 1e-3) {
        h = 1.0 - v / 2.0 + v * v / 3.0 - v * v * v / 4.0;
        dh = -0.5 + 2.0 * v / 3.0 - 0.75 * v * v;
      } else {
        const double L = std::log1p(v);
        h = L / v;
        dh = (v / (1.0 + v) - L) / (v * v);
      }
      g = std::sqrt(h);
      k = dh / (h * c2_);
    }
    for (int i = 0; i < n; ++i) r[i] = g * e(i);
    if (J) {
      Eigen::Matrix<double, 3, 6> De;
      De.leftCols<3>() = -row.A;
      De.rightCols<3>() = row.A * skew(Rp) * RJr;
      // dr/dx = g (De + k e (e^T De)).
      const Eigen::Matrix<double, 1, 6> eDe = e.transpose() * De;
      for (int i = 0; i < n; ++i) {
        Eigen::Map<Eigen::Matrix<double, 1, 6>> Ji(J + 6 * i);
        Ji = g * (De.row(i) + k * e(i) * eDe);
      }
      J += 6 * n;
    }
    r += n;
  }
  return true;
}

namespace {

// Ends one LM solve once a successful step is shorter than the convergence tolerances
// (translation [m], rotation [rad] parts of the step on x = [dp, dtheta]).
class StepConvergence : public ceres::IterationCallback {
 public:
  StepConvergence(const double* x, double tol_t, double tol_r)
      : x_(x), tol_t_(tol_t), tol_r_(tol_r) {
    last_ = Eigen::Map<const Vec6>(x_);
  }
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    const Vec6 now = Eigen::Map<const Vec6>(x_);
    const Vec6 step = now - last_;
    last_ = now;
    if (s.iteration > 0 && s.step_is_successful && step.head<3>().norm() < tol_t_ &&
        step.tail<3>().norm() < tol_r_)
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const double* x_;
  double tol_t_, tol_r_;
  Vec6 last_;
};

}  // namespace

IcpResult registerScan(const std::vector<Feature>& features, const DynamicOctreeMap& map,
                       const Pose& initial, const PosePrior* prior, const IcpParams& params) {
  checkParams(params);
  IcpResult result;
  result.T = initial;
  // Cauchy on residuals whitened by point_sigma: scale in those units.
  const double loss_scale = params.robust_scale / params.point_sigma;
  std::vector<Correspondence> corr;
  Pose T_assoc = initial;  // where `corr` was found
  for (int it = 0; it < params.max_iterations; ++it) {
    corr = findCorrespondences(features, map, result.T, params);
    T_assoc = result.T;
    result.iterations = it + 1;
    if (static_cast<int>(corr.size()) < params.min_correspondences) {
      result.valid = false;
      return result;
    }
    ceres::Problem problem;
    double x[6] = {0, 0, 0, 0, 0, 0};
    problem.AddParameterBlock(x, 6);
    problem.AddResidualBlock(
        new MultiMetricBatchCost(result.T, corr, params.point_sigma, loss_scale), nullptr, x);
    if (prior) problem.AddResidualBlock(new PosePriorCost(result.T, *prior), nullptr, x);
    ceres::Solver::Options so;
    so.minimizer_type = ceres::TRUST_REGION;
    so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    so.max_num_iterations = params.max_solver_iterations;
    so.num_threads = 1;  // deterministic replay
    so.logging_type = ceres::SILENT;
    StepConvergence step_check(x, params.convergence_translation, params.convergence_rotation);
    so.callbacks.push_back(&step_check);
    so.update_state_every_iteration = true;  // the callback reads x
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    const Vec6 xi = Eigen::Map<const Vec6>(x);
    result.T = result.T.boxplus(xi);
    if (xi.head<3>().norm() < params.convergence_translation &&
        xi.tail<3>().norm() < params.convergence_rotation) {
      result.converged = true;
      break;
    }
    const bool solve_converged = summary.termination_type == ceres::CONVERGENCE ||
                                 summary.termination_type == ceres::USER_SUCCESS;
    if (solve_converged && xi.head<3>().norm() < params.reassociation_translation &&
        xi.tail<3>().norm() < params.reassociation_rotation) {
      result.converged = true;
      break;
    }
  }

  // Normal matrix and residual variance of the geometric terms at the solution, with the last
  // correspondences unless the pose left their re-association neighbourhood.
  const Pose dT = T_assoc.inverse() * result.T;
  if (!(dT.t.norm() < params.reassociation_translation &&
        logSO3(dT.R).norm() < params.reassociation_rotation)) {
    corr = findCorrespondences(features, map, result.T, params);
    if (static_cast<int>(corr.size()) < params.min_correspondences) return result;
  }
  const double c2 = params.robust_scale * params.robust_scale;
  double weighted_sq = 0, rho_sum = 0;
  const double zero[6] = {0, 0, 0, 0, 0, 0};
  const double* pars[1] = {zero};
  for (const auto& c : corr) {
    const Mat3 A = metricMatrix(c);
    const int n = residualDim(c.type);
    double r[3], jac[18];
    double* jacs[1] = {jac};
    if (n == 1)
      MultiMetricCost<1>(result.T, c.p, c.q, A.topRows<1>(), c.weight).Evaluate(pars, r, jacs);
    else
      MultiMetricCost<3>(result.T, c.p, c.q, A, c.weight).Evaluate(pars, r, jacs);
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>> J(jac, n, 6);
    const double sq = Eigen::Map<const Eigen::VectorXd>(r, n).squaredNorm();
    // IRLS weight of the Cauchy loss rho(s) = c^2 log(1 + s/c^2): rho'(s) = 1 / (1 + s/c^2).
    const double rho1 = 1.0 / (1.0 + sq / c2);
    result.normal_matrix += rho1 * J.transpose() * J;
    weighted_sq += rho1 * sq;
    rho_sum += rho1 * n;
    result.residual_dimension += n;
    result.num_correspondences[static_cast<int>(c.type)]++;
  }
  result.rmse = std::sqrt(weighted_sq / std::max(1.0, rho_sum));
  result.residual_variance = std::max(params.min_residual_sigma * params.min_residual_sigma,
                                      weighted_sq / std::max(1.0, rho_sum - 6.0));
  result.valid = true;
  return result;
}

}  // namespace lidar
}  // namespace superodom
