#include "core/graph/marginalization_factor.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>

#include <Eigen/Geometry>

#include "core/graph/factor_utils.h"
#include "core/imu/so3.h"

namespace superodom {

MarginalizationFactor::MarginalizationFactor(std::vector<BlockInfo> blocks, Eigen::MatrixXd J,
                                             Eigen::VectorXd r0)
    : blocks_(std::move(blocks)), J_(std::move(J)), r0_(std::move(r0)) {
  int n = 0;
  for (const BlockInfo& b : blocks_) {
    if (!b.ptr || b.ambient <= 0 || b.tangent <= 0) {
      throw std::invalid_argument("MarginalizationFactor: invalid parameter block");
    }
    tangent_offset_.push_back(n);
    n += b.tangent;
    x0_.emplace_back(b.ptr, b.ptr + b.ambient);
    mutable_parameter_block_sizes()->push_back(b.ambient);
  }
  if (J_.cols() != n || J_.rows() != r0_.size() || J_.rows() == 0) {
    throw std::invalid_argument("MarginalizationFactor: J is " + std::to_string(J_.rows()) + "x" +
                                std::to_string(J_.cols()) + ", expected " +
                                std::to_string(r0_.size()) + "x" + std::to_string(n));
  }
  if (!J_.allFinite() || !r0_.allFinite()) {
    throw std::invalid_argument("MarginalizationFactor: non-finite prior");
  }
  set_num_residuals(static_cast<int>(J_.rows()));
}

std::unique_ptr<MarginalizationFactor> MarginalizationFactor::fromCovariance(
    std::vector<BlockInfo> blocks, const Eigen::MatrixXd& covariance) {
  const int n = static_cast<int>(covariance.rows());
  if (covariance.cols() != n) throw std::invalid_argument("PriorFactor: covariance not square");
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (covariance + covariance.transpose()));
  if (!covariance.allFinite() || llt.info() != Eigen::Success) {
    throw std::invalid_argument("PriorFactor: covariance not finite positive definite");
  }
  Eigen::MatrixXd S = Eigen::MatrixXd::Identity(n, n);
  llt.matrixL().solveInPlace(S);
  return std::make_unique<MarginalizationFactor>(std::move(blocks), S, Eigen::VectorXd::Zero(n));
}

std::vector<double*> MarginalizationFactor::parameterPointers() const {
  std::vector<double*> p;
  for (const BlockInfo& b : blocks_) p.push_back(b.ptr);
  return p;
}

bool MarginalizationFactor::Evaluate(double const* const* parameters, double* residuals,
                                     double** jacobians) const {
  const int n = static_cast<int>(J_.cols());
  Eigen::VectorXd dx(n);
  std::vector<Eigen::Matrix3d> jr_inv(blocks_.size(), Eigen::Matrix3d::Identity());
  for (size_t k = 0; k < blocks_.size(); ++k) {
    const BlockInfo& b = blocks_[k];
    const double* x = parameters[k];
    const double* x0 = x0_[k].data();
    const int o = tangent_offset_[k];
    if (b.kind == BlockKind::kPose) {
      for (int i = 0; i < 3; ++i) dx(o + i) = x[i] - x0[i];
      const Eigen::Map<const Eigen::Quaterniond> q(x + 3), q0(x0 + 3);
      const Eigen::Vector3d dth = so3::Log(Eigen::Quaterniond(q0.conjugate() * q));
      dx.segment<3>(o + 3) = dth;
      jr_inv[k] = so3::JrInv(dth);
    } else {
      for (int i = 0; i < b.tangent; ++i) dx(o + i) = x[i] - x0[i];
    }
  }
  const int m = static_cast<int>(J_.rows());
  Eigen::Map<Eigen::VectorXd>(residuals, m) = r0_ + J_ * dx;
  if (!jacobians) return true;
  for (size_t k = 0; k < blocks_.size(); ++k) {
    if (!jacobians[k]) continue;
    const BlockInfo& b = blocks_[k];
    const int o = tangent_offset_[k];
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> out(
        jacobians[k], m, b.ambient);
    out.setZero();
    if (b.kind == BlockKind::kPose) {
      out.leftCols(3) = J_.middleCols(o, 3);
      out.middleCols(3, 3) = J_.middleCols(o + 3, 3) * jr_inv[k];
    } else {
      out.leftCols(b.tangent) = J_.middleCols(o, b.tangent);
    }
  }
  return true;
}

std::unique_ptr<MarginalizationFactor> marginalize(const std::vector<MarginalizationTerm>& terms,
                                                   const std::vector<double*>& marginalized) {
  // Order: removed blocks first, then kept blocks in order of first appearance.
  std::vector<BlockInfo> order_m, order_r;
  auto is_marg = [&](double* p) {
    return std::find(marginalized.begin(), marginalized.end(), p) != marginalized.end();
  };
  std::map<double*, bool> seen;
  for (const MarginalizationTerm& t : terms) {
    for (const BlockInfo& b : t.blocks) {
      if (seen[b.ptr]) continue;
      seen[b.ptr] = true;
      (is_marg(b.ptr) ? order_m : order_r).push_back(b);
    }
  }
  if (order_r.empty()) return nullptr;
  std::map<double*, int> offset;
  int n_m = 0, n = 0;
  for (const BlockInfo& b : order_m) offset[b.ptr] = n, n += b.tangent;
  n_m = n;
  for (const BlockInfo& b : order_r) offset[b.ptr] = n, n += b.tangent;

  // The whitened, linearised terms stacked as [A | b] (tangent columns, removed blocks first).
  int rows = 0;
  for (const MarginalizationTerm& t : terms) rows += t.cost->num_residuals();
  Eigen::MatrixXd Ab = Eigen::MatrixXd::Zero(std::max(rows, n + 1), n + 1);
  int row = 0;
  for (const MarginalizationTerm& t : terms) {
    const int m = t.cost->num_residuals();
    const auto& sizes = t.cost->parameter_block_sizes();
    std::vector<const double*> params;
    std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> jac;
    std::vector<double*> jac_ptrs;
    for (size_t k = 0; k < t.blocks.size(); ++k) {
      params.push_back(t.blocks[k].ptr);
      jac.emplace_back(m, sizes[k]);
    }
    for (auto& j : jac) jac_ptrs.push_back(j.data());
    Eigen::VectorXd r(m);
    if (!t.cost->Evaluate(params.data(), r.data(), jac_ptrs.data()) || !r.allFinite()) {
      throw std::runtime_error(
          "marginalize: a factor failed to evaluate at the linearisation point");
    }
    double scale = 1.0;
    if (t.loss) {
      double rho[3];
      t.loss->Evaluate(r.squaredNorm(), rho);
      scale = std::sqrt(std::max(rho[1], 0.0));
    }
    for (size_t k = 0; k < t.blocks.size(); ++k) {
      // Tangent Jacobians: the first `tangent` columns (lifted convention for poses). A block
      // listed twice in one term adds up.
      Ab.block(row, offset[t.blocks[k].ptr], m, t.blocks[k].tangent) +=
          scale * jac[k].leftCols(t.blocks[k].tangent);
    }
    Ab.block(row, n, m, 1) = scale * r;
    row += m;
  }
  if (!Ab.allFinite()) throw std::runtime_error("marginalize: non-finite Jacobian");
  // Square-root marginalisation: Q^T [A_m A_r b] = [R_mm R_mr c_m; 0 R_rr c_r; 0 0 e]. The rows
  // [R_rr | c_r] are the information on the kept blocks once the removed ones are eliminated,
  // H* = R_rr^T R_rr and g* = R_rr^T c_r: the Schur complement H_rr - H_rm H_mm^+ H_mr, computed
  // without forming H. Forming H squares the condition number: two nodes a few ms apart put
  // ~1e12 of bias random-walk information next to metre-level position terms, and the
  // eigenvalue floor that H then needs discarded (or, in H_mm, kept) the weak directions. QR
  // works at the square root's conditioning, and a rank-deficient A_m (a removed direction no
  // term observes) needs no floor: R_rr is then A_r projected off the range of A_m.
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(Ab);
  const Eigen::MatrixXd R = qr.matrixQR().topRows(n + 1).triangularView<Eigen::Upper>();
  const int n_r = n - n_m;
  const Eigen::MatrixXd J = R.block(n_m, n_m, n_r, n_r);
  const Eigen::VectorXd r0 = R.block(n_m, n, n_r, 1);
  return std::make_unique<MarginalizationFactor>(order_r, J, r0);
}

}  // namespace superodom
