// Linear prior factor from marginalisation (Schur complement), also used for the initial prior.
//
// Marginalising the oldest node (paper Sec. IV-A sliding window; Leutenegger et al. 2015,
// VINS-Mono Sec. VI-F): every factor touching the removed blocks is linearised at the current
// estimate x0 (the linearisation point, kept as the "first-estimate" values of the remaining
// blocks), giving H dx = -b over the tangent of [removed m, kept r]. The Schur complement
//   H* = H_rr - H_rm H_mm^-1 H_mr,   b* = b_r - H_rm H_mm^-1 b_m
// is the information left on the kept blocks. With H* = V diag(s) V^T the prior is written as a
// residual whitened by the square root of the information:
//   r(x) = r0 + J (x [-] x0),  J = diag(sqrt(s)) V^T,  r0 = diag(1/sqrt(s)) V^T b*
// so that 1/2 |r|^2 = 1/2 dx^T H* dx + b*^T dx + const. Its Jacobian J is fixed at x0 (first
// estimates); x [-] x0 is [p - p0, Log(q0^-1 q)] for poses (the rotation part's derivative
// Jr^-1 is applied), x - x0 otherwise.
#pragma once

#include <ceres/cost_function.h>
#include <ceres/loss_function.h>

#include <Eigen/Core>
#include <memory>
#include <vector>

namespace superodom {

enum class BlockKind { kEuclidean, kPose };

// A parameter block as the marginalisation sees it.
struct BlockInfo {
  double* ptr = nullptr;
  int ambient = 0;  // values in the block (7 for a pose)
  int tangent = 0;  // tangent dimension (6 for a pose)
  BlockKind kind = BlockKind::kEuclidean;
};

inline BlockInfo poseBlock(double* p) { return {p, 7, 6, BlockKind::kPose}; }
inline BlockInfo euclideanBlock(double* p, int size) {
  return {p, size, size, BlockKind::kEuclidean};
}

class MarginalizationFactor : public ceres::CostFunction {
 public:
  // blocks: the kept blocks (their current values are taken as x0); J: m x (sum of tangents);
  // r0: m. Throws std::invalid_argument on inconsistent sizes or non-finite input.
  MarginalizationFactor(std::vector<BlockInfo> blocks, Eigen::MatrixXd J, Eigen::VectorXd r0);

  // A prior x ~ N(current values, covariance) over the concatenated tangents of `blocks`
  // (r0 = 0, J = S with S^T S = covariance^-1).
  static std::unique_ptr<MarginalizationFactor> fromCovariance(std::vector<BlockInfo> blocks,
                                                               const Eigen::MatrixXd& covariance);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  const std::vector<BlockInfo>& blocks() const { return blocks_; }
  std::vector<double*> parameterPointers() const;
  const Eigen::MatrixXd& jacobian() const { return J_; }
  const Eigen::VectorXd& residualAtLinearization() const { return r0_; }
  const std::vector<std::vector<double>>& linearizationPoint() const { return x0_; }

 private:
  std::vector<BlockInfo> blocks_;
  std::vector<std::vector<double>> x0_;
  std::vector<int> tangent_offset_;
  Eigen::MatrixXd J_;
  Eigen::VectorXd r0_;
};

// One factor to be folded into the prior: its cost, optional loss and its blocks in the order
// the cost function expects them.
struct MarginalizationTerm {
  const ceres::CostFunction* cost = nullptr;
  const ceres::LossFunction* loss = nullptr;
  std::vector<BlockInfo> blocks;
};

// Linearises `terms` at the current block values, eliminates the blocks whose pointers are in
// `marginalized`, and returns the prior on the remaining blocks (in order of first appearance),
// or nullptr when no block remains. Robust losses are applied by scaling each term's residual
// and Jacobian with sqrt(rho'(|r|^2)) (iteratively-reweighted least squares at x0).
// Throws std::runtime_error if a cost function fails to evaluate.
std::unique_ptr<MarginalizationFactor> marginalize(const std::vector<MarginalizationTerm>& terms,
                                                   const std::vector<double*>& marginalized);

}  // namespace superodom
