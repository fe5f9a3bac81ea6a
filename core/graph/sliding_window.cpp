#include "core/graph/sliding_window.h"

#include <ceres/solver.h>

#include <algorithm>
#include <cmath>

#include <Eigen/QR>
#include <stdexcept>
#include <string>

#include "core/graph/absolute_pose_factor.h"
#include "core/graph/absolute_position_factor.h"
#include "core/graph/body_velocity_factor.h"
#include "core/graph/gauge_anchor_factor.h"
#include "core/graph/imu_factor.h"
#include "core/graph/relative_pose_factor.h"
#include "core/imu/so3.h"

namespace superodom {

namespace {

std::unique_ptr<ceres::LossFunction> makeLoss(RobustLoss loss, double param, const char* who) {
  if (loss == RobustLoss::kNone) return nullptr;
  if (!(param > 0.0) || !std::isfinite(param)) {
    throw std::invalid_argument(std::string(who) + ": robust loss parameter must be > 0, got " +
                                std::to_string(param));
  }
  if (loss == RobustLoss::kHuber) return std::make_unique<ceres::HuberLoss>(param);
  return std::make_unique<ceres::CauchyLoss>(param);
}

bool touches(const std::vector<BlockInfo>& blocks, const std::vector<double*>& ptrs) {
  for (const BlockInfo& b : blocks) {
    if (std::find(ptrs.begin(), ptrs.end(), b.ptr) != ptrs.end()) return true;
  }
  return false;
}

}  // namespace

SlidingWindowGraph::SlidingWindowGraph(const WindowOptions& options) : options_(options) {
  if (options.window_size < 1) throw std::invalid_argument("SlidingWindowGraph: window_size < 1");
  if (options.max_iterations < 1) {
    throw std::invalid_argument("SlidingWindowGraph: max_iterations < 1");
  }
  if (!(options.gravity > 0.0)) throw std::invalid_argument("SlidingWindowGraph: gravity <= 0");
}

SlidingWindowGraph::~SlidingWindowGraph() = default;

void SlidingWindowGraph::writeNode(const NavState& x, Node* n) {
  n->t = x.t;
  const Eigen::Quaterniond q = x.q_WB.normalized();
  for (int i = 0; i < 3; ++i) {
    n->pose[i] = x.p_W[i];
    n->velocity[i] = x.v_W[i];
    n->bias[i] = x.b_a[i];
    n->bias[3 + i] = x.b_g[i];
  }
  n->pose[3] = q.x();
  n->pose[4] = q.y();
  n->pose[5] = q.z();
  n->pose[6] = q.w();
}

NavState SlidingWindowGraph::readNode(const Node& n) {
  NavState x;
  x.t = n.t;
  x.p_W = Eigen::Vector3d(n.pose[0], n.pose[1], n.pose[2]);
  x.q_WB = Eigen::Quaterniond(n.pose[6], n.pose[3], n.pose[4], n.pose[5]).normalized();
  x.v_W = Eigen::Vector3d(n.velocity[0], n.velocity[1], n.velocity[2]);
  x.b_a = Eigen::Vector3d(n.bias[0], n.bias[1], n.bias[2]);
  x.b_g = Eigen::Vector3d(n.bias[3], n.bias[4], n.bias[5]);
  return x;
}

void SlidingWindowGraph::initialize(const NavState& x0,
                                    const Eigen::Matrix<double, 15, 15>& prior_covariance) {
  if (!x0.p_W.allFinite() || !x0.v_W.allFinite() || !x0.q_WB.coeffs().allFinite() ||
      !x0.b_a.allFinite() || !x0.b_g.allFinite() || x0.q_WB.norm() < 1e-6) {
    throw std::invalid_argument("SlidingWindowGraph::initialize: state not finite");
  }
  nodes_.clear();
  factors_.clear();
  priors_.clear();
  enu_used_ = false;
  world_absolute_ = false;
  enu_held_ = false;
  std::fill(enu_, enu_ + 4, 0.0);
  auto node = std::make_unique<Node>();
  writeNode(x0, node.get());
  std::vector<BlockInfo> blocks = {poseBlock(node->pose), euclideanBlock(node->velocity, 3),
                                   euclideanBlock(node->bias, 6)};
  nodes_.push_back(std::move(node));
  held_covariance_ = prior_covariance.bottomRightCorner<9, 9>();
  resetAnchor();
  try {
    priors_.push_back(MarginalizationFactor::fromCovariance(blocks, prior_covariance));
  } catch (const std::invalid_argument& e) {
    nodes_.clear();
    throw std::invalid_argument(std::string("SlidingWindowGraph::initialize: ") + e.what());
  }
}

void SlidingWindowGraph::addNode(const NavState& guess,
                                 std::shared_ptr<ImuPreintegration> from_previous) {
  if (nodes_.empty()) throw std::logic_error("SlidingWindowGraph::addNode before initialize()");
  if (!from_previous && options_.imu_factors)
    throw std::invalid_argument("SlidingWindowGraph::addNode: null preintegration");
  const int64_t t_prev = nodes_.back()->t;
  if (guess.t <= t_prev) {
    throw std::invalid_argument("SlidingWindowGraph::addNode: t=" + std::to_string(guess.t) +
                                " ns is not after the newest node t=" + std::to_string(t_prev));
  }
  const double span = 1e-9 * static_cast<double>(guess.t - t_prev);
  if (from_previous && std::abs(from_previous->deltaTime() - span) > 1e-6) {
    throw std::invalid_argument("SlidingWindowGraph::addNode: preintegration spans " +
                                std::to_string(from_previous->deltaTime()) + " s, nodes are " +
                                std::to_string(span) + " s apart");
  }
  if (!guess.p_W.allFinite() || !guess.v_W.allFinite() || !guess.q_WB.coeffs().allFinite() ||
      guess.q_WB.norm() < 1e-6) {
    throw std::invalid_argument("SlidingWindowGraph::addNode: guess not finite");
  }
  Node& prev = *nodes_.back();
  auto node = std::make_unique<Node>();
  writeNode(guess, node.get());
  if (!options_.imu_factors) {
    // The weak link: the guess's motion relative to the newest node, T_B0_B1 = T_W_B0^-1 T_W_B1.
    const NavState x0 = readNode(prev);
    const Eigen::Vector3d t_B0_B1 = x0.q_WB.conjugate() * (guess.p_W - x0.p_W);
    const Eigen::Quaterniond q_B0_B1 = x0.q_WB.conjugate() * guess.q_WB.normalized();
    Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
    cov.diagonal().head<3>().setConstant(std::pow(options_.weak_link_sigma_translation, 2));
    cov.diagonal().tail<3>().setConstant(std::pow(options_.weak_link_sigma_rotation, 2));
    Node* n1 = node.get();
    nodes_.push_back(std::move(node));
    addFactor(std::make_unique<RelativePoseFactor>(t_B0_B1, q_B0_B1, cov), RobustLoss::kNone, 0.0,
              {poseBlock(prev.pose), poseBlock(n1->pose)}, "addNode");
    return;
  }
  auto imu = std::make_unique<ImuFactor>(from_previous, Eigen::Vector3d(0, 0, -options_.gravity));
  Factor f;
  f.id = next_id_++;
  f.imu = imu.get();
  f.cost = std::move(imu);
  f.preintegration = std::move(from_previous);
  f.blocks = {
      poseBlock(prev.pose),  euclideanBlock(prev.velocity, 3),  euclideanBlock(prev.bias, 6),
      poseBlock(node->pose), euclideanBlock(node->velocity, 3), euclideanBlock(node->bias, 6)};
  nodes_.push_back(std::move(node));
  factors_.push_back(std::move(f));
}

bool SlidingWindowGraph::hasNode(int64_t t) const {
  return std::any_of(nodes_.begin(), nodes_.end(), [t](const auto& n) { return n->t == t; });
}

std::vector<int64_t> SlidingWindowGraph::nodeTimes() const {
  std::vector<int64_t> t;
  for (const auto& n : nodes_) t.push_back(n->t);
  return t;
}

SlidingWindowGraph::Node& SlidingWindowGraph::nodeAt(int64_t t, const char* who) {
  for (auto& n : nodes_) {
    if (n->t == t) return *n;
  }
  throw std::invalid_argument(std::string("SlidingWindowGraph::") + who +
                              ": no node at t=" + std::to_string(t) + " ns");
}

int SlidingWindowGraph::addFactor(std::unique_ptr<ceres::CostFunction> cost, RobustLoss loss,
                                  double loss_param, std::vector<BlockInfo> blocks,
                                  const char* who) {
  Factor f;
  f.id = next_id_++;
  f.loss = makeLoss(loss, loss_param, who);
  f.cost = std::move(cost);
  f.blocks = std::move(blocks);
  factors_.push_back(std::move(f));
  return factors_.back().id;
}

int SlidingWindowGraph::addRelativePose(int64_t t0, int64_t t1, const Eigen::Vector3d& t_B0_B1,
                                        const Eigen::Quaterniond& q_B0_B1,
                                        const Eigen::Matrix<double, 6, 6>& cov, RobustLoss loss,
                                        double loss_param) {
  if (t0 == t1) throw std::invalid_argument("SlidingWindowGraph::addRelativePose: t0 == t1");
  Node& n0 = nodeAt(t0, "addRelativePose");
  Node& n1 = nodeAt(t1, "addRelativePose");
  return addFactor(std::make_unique<RelativePoseFactor>(t_B0_B1, q_B0_B1, cov), loss, loss_param,
                   {poseBlock(n0.pose), poseBlock(n1.pose)}, "addRelativePose");
}

int SlidingWindowGraph::addAbsolutePosition(int64_t t, const Eigen::Vector3d& p,
                                            const Eigen::Vector3d& lever_B, bool in_enu,
                                            const Eigen::Matrix3d& cov, RobustLoss loss,
                                            double loss_param) {
  Node& n = nodeAt(t, "addAbsolutePosition");
  if (!in_enu) {
    world_absolute_ = true;
    return addFactor(std::make_unique<AbsolutePositionFactor>(p, lever_B, cov), loss, loss_param,
                     {poseBlock(n.pose)}, "addAbsolutePosition");
  }
  auto cost = std::make_unique<AbsolutePositionEnuFactor>(p, lever_B, cov);  // validates first
  if (!enu_used_) {
    // First fix: yaw 0 (unobservable from one fix) and the translation that makes it exact.
    const NavState x = readNode(n);
    const Eigen::Vector3d x_W = x.p_W + x.q_WB * lever_B;
    enu_[0] = 0.0;
    if (options_.estimate_enu_alignment) {
      for (int i = 0; i < 3; ++i) enu_[1 + i] = p[i] - x_W[i];
    }
    enu_used_ = true;
    enu_first_fix_[0] = p.x();
    enu_first_fix_[1] = p.y();
  } else if (!enu_held_ && options_.enu_freeze_baseline > 0.0 &&
             std::hypot(p.x() - enu_first_fix_[0], p.y() - enu_first_fix_[1]) >=
                 options_.enu_freeze_baseline) {
    enu_held_ = true;  // at the estimate of the last solve, which saw a baseline just short of it
  }
  return addFactor(std::move(cost), loss, loss_param, {poseBlock(n.pose), euclideanBlock(enu_, 4)},
                   "addAbsolutePosition");
}

int SlidingWindowGraph::addAbsolutePose(int64_t t, const Eigen::Vector3d& p_W,
                                        const Eigen::Quaterniond& q_WB,
                                        const Eigen::Matrix<double, 6, 6>& cov, RobustLoss loss,
                                        double loss_param) {
  Node& n = nodeAt(t, "addAbsolutePose");
  world_absolute_ = true;
  return addFactor(std::make_unique<AbsolutePoseFactor>(p_W, q_WB, cov), loss, loss_param,
                   {poseBlock(n.pose)}, "addAbsolutePose");
}

int SlidingWindowGraph::addBodyVelocity(int64_t t, const Eigen::Vector3d& v_B,
                                        const Eigen::Matrix3d& cov, RobustLoss loss,
                                        double loss_param) {
  Node& n = nodeAt(t, "addBodyVelocity");
  return addFactor(std::make_unique<BodyVelocityFactor>(v_B, cov), loss, loss_param,
                   {poseBlock(n.pose), euclideanBlock(n.velocity, 3)}, "addBodyVelocity");
}

void SlidingWindowGraph::rebias() {
  for (Factor& f : factors_) {
    if (!f.imu) continue;
    const double* b = f.blocks[2].ptr;  // bias_i
    const Eigen::Vector3d ba(b[0], b[1], b[2]), bg(b[3], b[4], b[5]);
    if ((ba - f.preintegration->biasA()).norm() > options_.rebias_threshold_acc ||
        (bg - f.preintegration->biasG()).norm() > options_.rebias_threshold_gyro) {
      f.preintegration->repropagate(ba, bg);
      f.imu->updateWhitening();
    }
  }
}

std::vector<BlockInfo> SlidingWindowGraph::allBlocks() const {
  std::vector<BlockInfo> blocks;
  for (const auto& n : nodes_) {
    blocks.push_back(poseBlock(n->pose));
    blocks.push_back(euclideanBlock(n->velocity, 3));
    blocks.push_back(euclideanBlock(n->bias, 6));
  }
  if (enu_used_) blocks.push_back(euclideanBlock(const_cast<double*>(enu_), 4));
  return blocks;
}

void SlidingWindowGraph::resetAnchor() {
  const NavState x = readNode(*nodes_.front());
  anchor_ = std::make_unique<GaugeAnchorFactor>(x.p_W, x.q_WB, options_.anchor_sigma_position,
                                                options_.anchor_sigma_yaw);
}

std::unique_ptr<ceres::Problem> SlidingWindowGraph::buildProblem(bool for_solve) const {
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  auto problem = std::make_unique<ceres::Problem>(po);
  auto* manifold = const_cast<PoseManifold*>(&pose_manifold_);
  for (const BlockInfo& b : allBlocks()) {
    problem->AddParameterBlock(b.ptr, b.ambient, b.kind == BlockKind::kPose ? manifold : nullptr);
  }
  if (enu_used_ && (!options_.estimate_enu_alignment || enu_held_)) {
    problem->SetParameterBlockConstant(const_cast<double*>(enu_));
  }
  if (for_solve && !options_.imu_factors) {
    for (const auto& n : nodes_) {
      problem->SetParameterBlockConstant(n->velocity);
      problem->SetParameterBlockConstant(n->bias);
    }
  }
  for (const Factor& f : factors_) {
    std::vector<double*> ptrs;
    for (const BlockInfo& b : f.blocks) ptrs.push_back(b.ptr);
    problem->AddResidualBlock(f.cost.get(), f.loss.get(), ptrs);
  }
  for (const auto& p : priors_) problem->AddResidualBlock(p.get(), nullptr, p->parameterPointers());
  if (for_solve && options_.anchor_gauge && !world_absolute_ && !enu_held_ && anchor_) {
    problem->AddResidualBlock(anchor_.get(), nullptr, nodes_.front()->pose);
  }
  return problem;
}

SlidingWindowGraph::SolveReport SlidingWindowGraph::solve() {
  SolveReport report;
  if (nodes_.empty()) throw std::logic_error("SlidingWindowGraph::solve before initialize()");
  rebias();
  auto problem = buildProblem(true);
  ceres::Solver::Options so;
  // The window's Hessian is block-tridiagonal (IMU factors link consecutive nodes): sparse
  // Cholesky is ~10x faster than dense at 10 nodes.
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  // Whitened IMU factors carry information up to ~1e10 (gyro random walk over 0.1 s); Ceres'
  // default initial radius (1e4) would damp the first Gauss-Newton steps so heavily that LM
  // needs ~10 iterations only to grow it. Start nearly undamped; LM still shrinks on failure.
  so.initial_trust_region_radius = 1e12;
  so.max_num_iterations = options_.max_iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  if (!options_.deterministic) so.max_solver_time_in_seconds = options_.max_solve_time_s;
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem.get(), &summary);
  report.iterations = static_cast<int>(summary.iterations.size()) - 1;  // [0] is the initial state
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.time_ms = 1e3 * summary.total_time_in_seconds;
  report.usable = summary.IsSolutionUsable();
  return report;
}

void SlidingWindowGraph::marginalizeOldest() {
  if (nodes_.size() < 2) {
    throw std::logic_error("SlidingWindowGraph::marginalizeOldest: needs at least 2 nodes, has " +
                           std::to_string(nodes_.size()));
  }
  Node& old = *nodes_.front();
  const std::vector<double*> removed = {old.pose, old.velocity, old.bias};
  std::vector<MarginalizationTerm> terms;
  for (const Factor& f : factors_) {
    if (touches(f.blocks, removed)) terms.push_back({f.cost.get(), f.loss.get(), f.blocks});
  }
  for (const auto& p : priors_) {
    if (touches(p->blocks(), removed)) terms.push_back({p.get(), nullptr, p->blocks()});
  }
  std::unique_ptr<MarginalizationFactor> prior = marginalize(terms, removed);
  factors_.erase(std::remove_if(factors_.begin(), factors_.end(),
                                [&](const Factor& f) { return touches(f.blocks, removed); }),
                 factors_.end());
  priors_.erase(std::remove_if(priors_.begin(), priors_.end(),
                               [&](const auto& p) { return touches(p->blocks(), removed); }),
                priors_.end());
  if (prior) priors_.push_back(std::move(prior));
  nodes_.pop_front();
  resetAnchor();  // the new oldest node, at its current estimate
}

NavState SlidingWindowGraph::state(size_t i) const {
  if (i >= nodes_.size()) {
    throw std::out_of_range("SlidingWindowGraph::state: index " + std::to_string(i) + " >= size " +
                            std::to_string(nodes_.size()));
  }
  return readNode(*nodes_[i]);
}

NavState SlidingWindowGraph::newest() const {
  if (nodes_.empty()) throw std::out_of_range("SlidingWindowGraph::newest: empty graph");
  return readNode(*nodes_.back());
}

Eigen::Matrix<double, 15, 15> SlidingWindowGraph::covariance(size_t i) const {
  return covariance(i, nodes_.size() <= kDenseCovarianceMaxNodes ? CovarianceMethod::kDense
                                                                 : CovarianceMethod::kBanded);
}

Eigen::Matrix<double, 15, 15> SlidingWindowGraph::covariance(size_t i,
                                                             CovarianceMethod method) const {
  if (i >= nodes_.size()) {
    throw std::out_of_range("SlidingWindowGraph::covariance: index " + std::to_string(i) +
                            " >= size " + std::to_string(nodes_.size()));
  }
  // Nothing held constant, so every block keeps its columns in the Jacobian (15 per node).
  auto problem = buildProblem(false);
  const std::vector<BlockInfo> blocks = allBlocks();
  ceres::Problem::EvaluateOptions eo;
  eo.num_threads = 1;
  for (const BlockInfo& b : blocks) eo.parameter_blocks.push_back(b.ptr);
  ceres::CRSMatrix crs;
  double cost = 0.0;
  problem->Evaluate(eo, &cost, nullptr, nullptr, &crs);
  const int n = crs.num_cols;
  // Whitened Jacobian (tangent columns), scaled to unit column norms, with a ridge of kRidge
  // per scaled column below it. The covariance comes from its QR factor, not from
  // H = J^T J: the window's information spans ~1e18 (bias random walk between nodes a few ms
  // apart against metre-level GNSS terms), and forming H squares that condition number so that
  // any regularisation H needs swamps the weak directions. (A ridge relative to H's largest
  // entry capped every variance at ~1e-6: sd 1 mm on a GNSS-driven window.) The ridge keeps
  // unobservable directions (ENU yaw from one fix, held blocks without columns) finite and huge;
  // its square (1e-24) must stay below the weakest observed direction of the scaled Jacobian,
  // ~1e-20 with nodes 1 ms apart (tests/graph: CloseNodesKeepTheCovarianceOfWeakDirections).
  constexpr double kRidge = 1e-12;
  const int offset = static_cast<int>(15 * i);
  Eigen::Matrix<double, 15, 15> Ps;
  Eigen::VectorXd d(n);
  if (method == CovarianceMethod::kDense) {
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows + n, n);
    for (int r = 0; r < crs.num_rows; ++r) {
      for (int a = crs.rows[r]; a < crs.rows[r + 1]; ++a) J(r, crs.cols[a]) += crs.values[a];
    }
    for (int k = 0; k < n; ++k) {
      const double norm = J.col(k).norm();
      d[k] = norm > 0.0 ? 1.0 / norm : 1.0;
    }
    J = J * d.asDiagonal();
    J.bottomRows(n).diagonal().setConstant(kRidge);
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(J);
    const Eigen::MatrixXd R = qr.matrixQR().topRows(n).triangularView<Eigen::Upper>();
    // Scaled covariance block of node i: (R^-T E)^T (R^-T E), E selecting its 15 columns.
    Eigen::MatrixXd Y = Eigen::MatrixXd::Zero(n, 15);
    Y.block(offset, 0, 15, 15).setIdentity();
    R.transpose().triangularView<Eigen::Lower>().solveInPlace(Y);
    Ps = Y.transpose() * Y;
  } else {
    Ps = bandedCovariance(crs, i, kRidge, d);
  }
  Eigen::Matrix<double, 15, 15> P =
      d.segment(offset, 15).asDiagonal() * Ps * d.segment(offset, 15).asDiagonal();
  if (!options_.imu_factors) {
    // Velocity and biases are not estimated here: report what the initial prior said of them,
    // uncorrelated with the pose.
    P.block<6, 9>(0, 6).setZero();
    P.block<9, 6>(6, 0).setZero();
    P.block<9, 9>(6, 6) = held_covariance_;
  }
  return 0.5 * (P + P.transpose());
}

// The same scaled covariance block as the dense path, from a QR of the same Jacobian done block
// by block. With node i's columns last, R^-T E is zero above them, so the block is
// (R_ii^T R_ii)^-1 with R_ii the last 15x15 diagonal block of R, and the rows of R belonging to
// the other columns are never needed. The columns are eliminated one parameter block at a time
// (the older nodes oldest first, the newer ones newest first, then T_E_W, node i last): a
// Householder QR of just the rows that touch the block (the factors at that node, its ridge
// rows and the rows carried over from the previous step) leaves, below the block's pivot rows,
// the square-root information of what remains, which carries on to the next block. Every
// factor touches one node or two consecutive ones (the marginalisation prior a few of the
// oldest), so each step is a small dense QR and the cost grows linearly with the window (the
// dense QR's is cubic: a 100-node window cost 0.3 s per call, 76 s of CPU per 10 s of input).
Eigen::Matrix<double, 15, 15> SlidingWindowGraph::bandedCovariance(const ceres::CRSMatrix& crs,
                                                                   size_t i, double ridge,
                                                                   Eigen::VectorXd& d) const {
  const int n = crs.num_cols;
  const int nodes = static_cast<int>(nodes_.size());
  const int target = static_cast<int>(i);
  // Parameter blocks in elimination order, as (first original column, size).
  std::vector<std::pair<int, int>> order;
  for (int k = 0; k < target; ++k) order.emplace_back(15 * k, 15);
  for (int k = nodes - 1; k > target; --k) order.emplace_back(15 * k, 15);
  if (n > 15 * nodes) order.emplace_back(15 * nodes, n - 15 * nodes);  // T_E_W
  order.emplace_back(15 * target, 15);
  std::vector<int> perm(n), block_of(n);  // original column -> elimination column -> step
  int next = 0;
  for (size_t b = 0; b < order.size(); ++b)
    for (int c = 0; c < order[b].second; ++c) {
      perm[order[b].first + c] = next;
      block_of[next++] = static_cast<int>(b);
    }
  Eigen::VectorXd norm2 = Eigen::VectorXd::Zero(n);
  for (int a = 0; a < crs.rows[crs.num_rows]; ++a)
    norm2[crs.cols[a]] += crs.values[a] * crs.values[a];
  for (int k = 0; k < n; ++k) d[k] = norm2[k] > 0.0 ? 1.0 / std::sqrt(norm2[k]) : 1.0;

  // A row of the (scaled, permuted) Jacobian: ascending elimination columns and their values.
  struct Row {
    std::vector<std::pair<int, double>> entries;
  };
  std::vector<std::vector<Row>> pending(order.size());  // rows by the step of their first column
  const auto add = [&](Row r) {
    if (r.entries.empty()) return;
    std::sort(r.entries.begin(), r.entries.end());
    pending[block_of[r.entries.front().first]].push_back(std::move(r));
  };
  for (int r = 0; r < crs.num_rows; ++r) {
    Row row;
    for (int a = crs.rows[r]; a < crs.rows[r + 1]; ++a)
      row.entries.emplace_back(perm[crs.cols[a]], crs.values[a] * d[crs.cols[a]]);
    add(std::move(row));
  }
  for (int k = 0; k < n; ++k) add(Row{{{perm[k], ridge}}});

  for (size_t b = 0; b < order.size(); ++b) {
    std::vector<Row>& rows = pending[b];
    // The frontal matrix: these rows over the union of their columns. The block's own columns
    // come first (every row starts in it, and its ridge rows cover each of its columns).
    std::vector<int> cols;
    for (const Row& r : rows)
      for (const auto& [c, v] : r.entries) cols.push_back(c);
    std::sort(cols.begin(), cols.end());
    cols.erase(std::unique(cols.begin(), cols.end()), cols.end());
    Eigen::MatrixXd F = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(rows.size()),
                                              static_cast<Eigen::Index>(cols.size()));
    for (size_t r = 0; r < rows.size(); ++r)
      for (const auto& [c, v] : rows[r].entries)
        F(static_cast<Eigen::Index>(r),
          std::lower_bound(cols.begin(), cols.end(), c) - cols.begin()) = v;
    const int pivots = order[b].second;
    const Eigen::HouseholderQR<Eigen::MatrixXd> qr(F);
    const Eigen::MatrixXd& QR = qr.matrixQR();  // R on and above the diagonal
    if (b + 1 == order.size()) {
      const Eigen::Matrix<double, 15, 15> R =
          QR.topLeftCorner<15, 15>().triangularView<Eigen::Upper>();
      const Eigen::Matrix<double, 15, 15> Y = R.transpose().triangularView<Eigen::Lower>().solve(
          Eigen::Matrix<double, 15, 15>::Identity());
      return Y.transpose() * Y;
    }
    // Rows of R past the block's pivots: the square-root information left on later columns.
    const Eigen::Index last = std::min(F.rows(), F.cols());
    for (Eigen::Index k = pivots; k < last; ++k) {
      Row row;
      for (Eigen::Index c = k; c < F.cols(); ++c)
        if (QR(k, c) != 0.0) row.entries.emplace_back(cols[static_cast<size_t>(c)], QR(k, c));
      add(std::move(row));
    }
    std::vector<Row>().swap(rows);
  }
  throw std::logic_error("SlidingWindowGraph::bandedCovariance: no target block");
}

void SlidingWindowGraph::setVelocity(size_t i, const Eigen::Vector3d& v_W) {
  if (i >= nodes_.size()) {
    throw std::out_of_range("SlidingWindowGraph::setVelocity: index " + std::to_string(i) +
                            " >= size " + std::to_string(nodes_.size()));
  }
  if (!v_W.allFinite()) throw std::invalid_argument("SlidingWindowGraph::setVelocity: not finite");
  for (int k = 0; k < 3; ++k) nodes_[i]->velocity[k] = v_W[k];
}

std::optional<std::pair<double, Eigen::Vector3d>> SlidingWindowGraph::enuAlignment() const {
  if (!enu_used_) return std::nullopt;
  return std::make_pair(enu_[0], Eigen::Vector3d(enu_[1], enu_[2], enu_[3]));
}

size_t SlidingWindowGraph::priorDimension() const {
  size_t d = 0;
  for (const auto& p : priors_) d += static_cast<size_t>(p->num_residuals());
  return d;
}

}  // namespace superodom
