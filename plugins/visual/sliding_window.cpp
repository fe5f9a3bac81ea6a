#include "sliding_window.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

namespace superodom::visual {
namespace {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Linear prior r = r0 + J * (x [-] x0) over keyframe states (pose on PoseManifold, vb), the
// result of the Schur complement (VINS-Mono's marginalisation factor). The rotation part of
// x [-] x0 is 2 vec(q0^-1 q), whose derivative is taken at first order.
class MarginalPriorCost : public ceres::CostFunction {
 public:
  MarginalPriorCost(const Eigen::MatrixXd& J, const Eigen::VectorXd& r0,
                    const std::vector<double>& x0, int num_kfs)
      : J_(J), r0_(r0), x0_(x0), n_(num_kfs) {
    set_num_residuals(static_cast<int>(r0.size()));
    for (int k = 0; k < n_; ++k) {
      mutable_parameter_block_sizes()->push_back(7);
      mutable_parameter_block_sizes()->push_back(9);
    }
  }
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const int m = num_residuals();
    Eigen::VectorXd dx(15 * n_);
    std::vector<Eigen::Matrix<double, 3, 4>> dq(n_);
    for (int k = 0; k < n_; ++k) {
      const double* x0 = &x0_[16 * k];
      const double* pose = x[2 * k];
      const double* vb = x[2 * k + 1];
      for (int i = 0; i < 3; ++i) dx(15 * k + i) = pose[i] - x0[i];
      const Eigen::Quaterniond q0(x0[6], x0[3], x0[4], x0[5]);
      const Eigen::Quaterniond q(pose[6], pose[3], pose[4], pose[5]);
      Eigen::Quaterniond e = q0.conjugate() * q;
      const double sign = e.w() < 0 ? -1.0 : 1.0;
      dx.segment<3>(15 * k + 3) = 2.0 * sign * e.vec();
      for (int i = 0; i < 9; ++i) dx(15 * k + 6 + i) = vb[i] - x0[7 + i];
      // d vec(a (x) q) / dq for a = q0^-1, storage (x, y, z, w).
      const Eigen::Quaterniond a = q0.conjugate();
      Eigen::Matrix<double, 3, 4> L;
      L << a.w(), -a.z(), a.y(), a.x(),  //
          a.z(), a.w(), -a.x(), a.y(),   //
          -a.y(), a.x(), a.w(), a.z();
      dq[k] = 2.0 * sign * L;
    }
    Eigen::Map<Eigen::VectorXd>(residuals, m) = r0_ + J_ * dx;
    if (jacobians) {
      for (int k = 0; k < n_; ++k) {
        if (jacobians[2 * k]) {
          Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 7, Eigen::RowMajor>> Jp(jacobians[2 * k],
                                                                                   m, 7);
          Jp.leftCols<3>() = J_.middleCols<3>(15 * k);
          Jp.rightCols<4>() = J_.middleCols<3>(15 * k + 3) * dq[k];
        }
        if (jacobians[2 * k + 1]) {
          Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 9, Eigen::RowMajor>> Jv(
              jacobians[2 * k + 1], m, 9);
          Jv = J_.middleCols<9>(15 * k + 6);
        }
      }
    }
    return true;
  }

 private:
  Eigen::MatrixXd J_;
  Eigen::VectorXd r0_;
  std::vector<double> x0_;
  int n_;
};

Eigen::Vector3d pOf(const double* pose) { return Eigen::Vector3d(pose[0], pose[1], pose[2]); }
Eigen::Quaterniond qOf(const double* pose) {
  return Eigen::Quaterniond(pose[6], pose[3], pose[4], pose[5]).normalized();
}

// Pose covariance [dp_W, dth_B] of a predicted state, or a fallback when not SPD.
Matrix6d poseCovariance(const Eigen::Matrix<double, 15, 15>& C, const BackEndParams& p) {
  Matrix6d P = 0.5 * (C.topLeftCorner<6, 6>() + C.topLeftCorner<6, 6>().transpose());
  Eigen::LLT<Matrix6d> llt(P);
  if (P.allFinite() && llt.info() == Eigen::Success && P.diagonal().minCoeff() > 1e-12) return P;
  Matrix6d F = Matrix6d::Zero();
  F.diagonal() << Eigen::Vector3d::Constant(p.fallback_position_sigma * p.fallback_position_sigma),
      Eigen::Vector3d::Constant(p.fallback_rotation_sigma * p.fallback_rotation_sigma);
  return F;
}

Eigen::Matrix<double, 9, 9> vbCovariance(const Eigen::Matrix<double, 15, 15>& C,
                                         const BackEndParams& p) {
  Eigen::Matrix<double, 9, 9> P = C.bottomRightCorner<9, 9>();
  P = 0.5 * (P + P.transpose()).eval();
  Eigen::LLT<Eigen::Matrix<double, 9, 9>> llt(P);
  if (P.allFinite() && llt.info() == Eigen::Success && P.diagonal().minCoeff() > 1e-14) return P;
  Eigen::Matrix<double, 9, 9> F = Eigen::Matrix<double, 9, 9>::Zero();
  F.diagonal() << Eigen::Vector3d::Constant(std::pow(p.fallback_velocity_sigma, 2)),
      Eigen::Vector3d::Constant(std::pow(p.fallback_acc_bias_sigma, 2)),
      Eigen::Vector3d::Constant(std::pow(p.fallback_gyro_bias_sigma, 2));
  return F;
}

}  // namespace

void linearise(const std::vector<std::shared_ptr<ceres::CostFunction>>& costs,
               const std::vector<std::shared_ptr<ceres::LossFunction>>& losses,
               const std::vector<std::vector<double*>>& blocks,
               const std::unordered_map<const double*, std::pair<int, int>>& index, int dim,
               Eigen::MatrixXd* H, Eigen::VectorXd* g) {
  H->setZero(dim, dim);
  g->setZero(dim);
  PoseManifold manifold;
  for (size_t t = 0; t < costs.size(); ++t) {
    const ceres::CostFunction& c = *costs[t];
    // Fast path (most terms): the reprojection cost gives its tangent Jacobians directly.
    if (const auto* rc = dynamic_cast<const ReprojectionCost*>(&c)) {
      Eigen::Vector2d r;
      Eigen::Matrix<double, 2, 6> Ja, Jk;
      Eigen::Vector2d Jrho;
      if (!rc->evaluateTangent(blocks[t].data(), r.data(), &Ja, &Jk, &Jrho)) continue;
      double w = 1.0;
      if (losses[t]) {
        double rho[3];
        losses[t]->Evaluate(r.squaredNorm(), rho);
        w = std::sqrt(std::max(rho[1], 0.0));
      }
      Eigen::Matrix<double, 2, 13> Jt;
      Jt << Ja, Jk, Jrho;
      Jt *= w;
      r *= w;
      const int sizes13[3] = {6, 6, 1}, col0[3] = {0, 6, 12};
      int off[3];
      for (int b = 0; b < 3; ++b) {
        const auto it = index.find(blocks[t][b]);
        off[b] = it == index.end() ? -1 : it->second.first;
      }
      for (int a = 0; a < 3; ++a) {
        if (off[a] < 0) continue;
        g->segment(off[a], sizes13[a]).noalias() +=
            Jt.middleCols(col0[a], sizes13[a]).transpose() * r;
        for (int b = 0; b < 3; ++b) {
          if (off[b] < 0) continue;
          H->block(off[a], off[b], sizes13[a], sizes13[b]).noalias() +=
              Jt.middleCols(col0[a], sizes13[a]).transpose() * Jt.middleCols(col0[b], sizes13[b]);
        }
      }
      continue;
    }
    const int m = c.num_residuals();
    const auto& sizes = c.parameter_block_sizes();
    std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(
        sizes.size());
    std::vector<double*> jptr(sizes.size());
    for (size_t b = 0; b < sizes.size(); ++b) {
      J[b].resize(m, sizes[b]);
      jptr[b] = J[b].data();
    }
    Eigen::VectorXd r(m);
    if (!c.Evaluate(blocks[t].data(), r.data(), jptr.data())) continue;
    double w = 1.0;
    if (losses[t]) {
      double rho[3];
      losses[t]->Evaluate(r.squaredNorm(), rho);
      w = std::sqrt(std::max(rho[1], 0.0));
    }
    r *= w;
    std::vector<Eigen::MatrixXd> Jt(sizes.size());
    std::vector<Eigen::Index> off(sizes.size());
    for (size_t b = 0; b < sizes.size(); ++b) {
      off[b] = -1;
      const auto it = index.find(blocks[t][b]);
      if (it == index.end()) continue;
      off[b] = it->second.first;
      if (sizes[b] == 7) {
        Eigen::Matrix<double, 7, 6, Eigen::RowMajor> P;
        manifold.PlusJacobian(blocks[t][b], P.data());
        Jt[b] = w * J[b] * P;
      } else {
        Jt[b] = w * J[b];
      }
    }
    for (size_t a = 0; a < sizes.size(); ++a) {
      if (off[a] < 0) continue;
      g->segment(off[a], Jt[a].cols()) += Jt[a].transpose() * r;
      for (size_t b = 0; b < sizes.size(); ++b) {
        if (off[b] < 0) continue;
        H->block(off[a], off[b], Jt[a].cols(), Jt[b].cols()) += Jt[a].transpose() * Jt[b];
      }
    }
  }
}

SlidingWindow::SlidingWindow(const BackEndParams& params, const Eigen::Isometry3d& T_B_C0,
                             double focal_px)
    : p_(params), T_B_C0_(T_B_C0), focal_(focal_px) {
  if (p_.window_size < 2) throw std::invalid_argument("back_end.window_size must be >= 2");
  if (!(p_.pixel_sigma > 0)) throw std::invalid_argument("back_end.pixel_sigma must be > 0");
}

void SlidingWindow::reset() {
  kfs_.clear();
  lms_.clear();
  prior_.reset();
}

SlidingWindow::Keyframe* SlidingWindow::find(uint64_t uid) {
  for (auto& k : kfs_)
    if (k.uid == uid) return &k;
  return nullptr;
}

void SlidingWindow::triangulatePending() {
  // Mono landmarks: two-view triangulation between the anchor and the latest observation once
  // the rays are at least min_triangulation_deg apart.
  for (auto& [id, lm] : lms_) {
    if (lm.initialised || lm.obs.empty()) continue;
    const Keyframe* a = find(lm.anchor);
    const Keyframe* k = find(lm.obs.rbegin()->first);
    if (!a || !k) continue;
    const Eigen::Isometry3d T_W_Ca = Eigen::Translation3d(pOf(a->pose)) * qOf(a->pose) * T_B_C0_;
    const Eigen::Isometry3d T_W_Ck = Eigen::Translation3d(pOf(k->pose)) * qOf(k->pose) * T_B_C0_;
    const Eigen::Vector3d ba =
        T_W_Ca.linear() * Eigen::Vector3d(lm.m_anchor.x(), lm.m_anchor.y(), 1);
    const Eigen::Vector2d& mk = lm.obs.rbegin()->second;
    const Eigen::Vector3d bk = T_W_Ck.linear() * Eigen::Vector3d(mk.x(), mk.y(), 1);
    const double ang = std::acos(std::clamp(ba.normalized().dot(bk.normalized()), -1.0, 1.0));
    if (ang < p_.min_triangulation_deg * M_PI / 180.0) continue;
    Eigen::Matrix<double, 3, 2> A;
    A.col(0) = ba;
    A.col(1) = -bk;
    const Eigen::Vector2d z =
        (A.transpose() * A)
            .ldlt()
            .solve(A.transpose() * (T_W_Ck.translation() - T_W_Ca.translation()));
    if (z(0) > p_.min_depth && z(0) < p_.max_depth && z(1) > p_.min_depth) {
      lm.rho = 1.0 / z(0);
      lm.initialised = true;
    }
  }
}

std::vector<SlidingWindow::Term> SlidingWindow::buildTerms(bool with_marginal_prior) {
  std::vector<Term> terms;
  const double w = focal_ / p_.pixel_sigma;
  auto huber = std::make_shared<ceres::HuberLoss>(p_.huber_px / p_.pixel_sigma);
  for (size_t i = 0; i < kfs_.size(); ++i) {
    Keyframe& k = kfs_[i];
    terms.push_back({std::shared_ptr<ceres::CostFunction>(
                         PosePriorFactor::create(k.prior_p, k.prior_q, k.prior_cov)),
                     nullptr,
                     {k.pose},
                     0,
                     false});
    if (k.vb_prior)
      terms.push_back(
          {std::shared_ptr<ceres::CostFunction>(VelocityBiasPriorFactor::create(k.vb0, k.vb_cov)),
           nullptr,
           {k.vb},
           0,
           false});
    if (i > 0 && k.imu)
      terms.push_back({std::shared_ptr<ceres::CostFunction>(
                           ImuFactor::create(*k.imu, p_.acc_random_walk, p_.gyro_random_walk)),
                       nullptr,
                       {kfs_[i - 1].pose, kfs_[i - 1].vb, k.pose, k.vb},
                       0,
                       false});
  }
  for (auto& [id, lm] : lms_) {
    if (!lm.initialised) continue;
    Keyframe* a = find(lm.anchor);
    if (!a) continue;
    const bool usable = lm.stereo || !lm.obs.empty();
    if (!usable) continue;
    if (lm.stereo && T_B_C1_) {
      const Eigen::Isometry3d T_C1_C0 = T_B_C1_->inverse() * T_B_C0_;
      terms.push_back({std::shared_ptr<ceres::CostFunction>(
                           StereoAnchorFactor::create(lm.m_anchor, lm.m_right, T_C1_C0, w)),
                       huber,
                       {&lm.rho},
                       id,
                       true});
    }
    if (lm.depth_prior)
      terms.push_back({std::shared_ptr<ceres::CostFunction>(
                           InverseDepthPriorFactor::create(lm.prior_rho, lm.prior_sigma)),
                       nullptr,
                       {&lm.rho},
                       id,
                       false});
    for (const auto& [uid, m] : lm.obs) {
      Keyframe* k = find(uid);
      if (!k) continue;
      terms.push_back({std::shared_ptr<ceres::CostFunction>(
                           ReprojectionFactor::create(lm.m_anchor, m, T_B_C0_, T_B_C0_, w)),
                       huber,
                       {a->pose, k->pose, &lm.rho},
                       id,
                       true});
    }
  }
  if (with_marginal_prior && prior_) {
    std::vector<double*> blocks;
    bool ok = true;
    for (uint64_t uid : prior_->kfs) {
      Keyframe* k = find(uid);
      if (!k) {
        ok = false;
        break;
      }
      blocks.push_back(k->pose);
      blocks.push_back(k->vb);
    }
    if (ok)
      terms.push_back({std::make_shared<MarginalPriorCost>(prior_->J, prior_->r0, prior_->x0,
                                                           static_cast<int>(prior_->kfs.size())),
                       nullptr, blocks, 0, false});
  }
  return terms;
}

WindowResult SlidingWindow::addKeyframe(const KeyframeInput& in) {
  if (!kfs_.empty() && in.t <= kfs_.back().t)
    throw std::invalid_argument("SlidingWindow::addKeyframe: keyframe time not increasing");
  Keyframe k;
  k.uid = next_uid_++;
  k.t = in.t;
  const Eigen::Quaterniond q = in.q_WB.normalized();
  for (int i = 0; i < 3; ++i) k.pose[i] = in.p_W[i];
  k.pose[3] = q.x();
  k.pose[4] = q.y();
  k.pose[5] = q.z();
  k.pose[6] = q.w();
  for (int i = 0; i < 3; ++i) {
    k.vb[i] = in.v_W[i];
    k.vb[3 + i] = in.b_a[i];
    k.vb[6 + i] = in.b_g[i];
  }
  k.imu = kfs_.empty() ? std::nullopt : in.imu_from_previous;
  k.prior_p = in.p_W;
  k.prior_q = q;
  k.prior_cov = poseCovariance(in.covariance, p_);
  // Velocity/bias prior where no marginalisation prior or IMU link carries them.
  k.vb_prior = kfs_.empty() || !k.imu;
  k.vb0 = Eigen::Map<const Eigen::Matrix<double, 9, 1>>(k.vb);
  k.vb_cov = vbCovariance(in.covariance, p_);
  kfs_.push_back(k);
  Keyframe& kf = kfs_.back();

  for (const auto& f : in.features) {
    auto it = lms_.find(f.id);
    if (it != lms_.end()) {
      it->second.obs[kf.uid] = f.m;
      continue;
    }
    Landmark lm;
    lm.id = f.id;
    lm.anchor = kf.uid;
    lm.m_anchor = f.m;
    lm.rho = 1.0 / p_.default_depth;
    if (f.has_stereo && T_B_C1_) {
      lm.stereo = true;
      lm.m_right = f.m_right;
      const Eigen::Isometry3d T_C0_C1 = T_B_C0_.inverse() * *T_B_C1_;
      const Eigen::Vector3d b0(f.m.x(), f.m.y(), 1), b1(f.m_right.x(), f.m_right.y(), 1);
      Eigen::Matrix<double, 3, 2> A;
      A.col(0) = b0;
      A.col(1) = -(T_C0_C1.linear() * b1);
      const Eigen::Vector2d z =
          (A.transpose() * A).ldlt().solve(A.transpose() * T_C0_C1.translation());
      if (z(0) > p_.min_depth && z(0) < p_.max_depth) {
        lm.rho = 1.0 / z(0);
        lm.initialised = true;
      } else {
        lm.stereo = false;
      }
    }
    if (f.has_depth_prior && f.depth > p_.min_depth && f.depth_sigma > 0) {
      lm.depth_prior = true;
      lm.prior_rho = 1.0 / f.depth;
      lm.prior_sigma = f.depth_sigma / (f.depth * f.depth);  // d rho = d depth / depth^2
      if (!lm.initialised) lm.rho = lm.prior_rho;
      lm.initialised = true;
    }
    lms_.emplace(f.id, lm);
  }
  triangulatePending();

  // Solve.
  std::vector<Term> terms = buildTerms(true);
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  WindowResult res;
  std::set<const double*> rhos;
  for (auto& t : terms) {
    problem.AddResidualBlock(t.cost.get(), t.loss.get(), t.blocks);
    if (t.visual) ++res.num_visual_residuals;
    if (t.landmark) rhos.insert(t.blocks.back());
  }
  for (auto& k2 : kfs_) problem.SetManifold(k2.pose, pose_manifold_.get());
  for (const double* r : rhos) {
    problem.SetParameterLowerBound(const_cast<double*>(r), 0, 1.0 / p_.max_depth);
    problem.SetParameterUpperBound(const_cast<double*>(r), 0, 1.0 / p_.min_depth);
  }
  res.num_landmarks = static_cast<int>(rhos.size());
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = p_.max_iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);

  // Reprojection statistics and outlier landmarks [px].
  double sum2 = 0;
  int n = 0;
  std::set<uint64_t> bad;
  const double w = focal_ / p_.pixel_sigma;
  for (auto& t : terms) {
    if (!t.visual) continue;
    double r[2];
    t.cost->Evaluate(t.blocks.data(), r, nullptr);
    const double e_px = std::hypot(r[0], r[1]) / w * focal_;
    if (e_px > p_.outlier_px) {
      bad.insert(t.landmark);
      continue;
    }
    sum2 += e_px * e_px;
    ++n;
  }
  res.reprojection_rms_px = n ? std::sqrt(sum2 / n) : 0.0;
  // Drop the outliers' terms before their landmarks (the terms point at their inverse depth).
  if (!bad.empty())
    terms.erase(std::remove_if(terms.begin(), terms.end(),
                               [&](const Term& t) { return t.landmark && bad.count(t.landmark); }),
                terms.end());
  for (uint64_t id : bad) {
    lms_.erase(id);
    res.outliers.push_back(id);
  }
  for (const auto& [id, lm] : lms_)
    if (lm.depth_prior) ++res.num_depth_priors;

  Keyframe& last = kfs_.back();
  res.p_W = pOf(last.pose);
  res.q_WB = qOf(last.pose);
  if (kfs_.size() >= 2) {
    const Keyframe& prev = kfs_[kfs_.size() - 2];
    const Eigen::Quaterniond qi = qOf(prev.pose), qj = qOf(last.pose);
    res.has_relative_pose = true;
    res.t0 = prev.t;
    res.t1 = last.t;
    res.T_B0_B1 = Eigen::Translation3d(qi.conjugate() * (pOf(last.pose) - pOf(prev.pose))) *
                  (qi.conjugate() * qj);
    res.T_B0_B1_fused = res.T_B0_B1;
    Eigen::Matrix<double, 6, 1> step;
    res.covariance = relativeCovariance(terms, &step);
    if (p_.visual_only_estimate && step.allFinite()) {
      // The ABI's tangent of T_B0_B1: translation additive in B0, rotation on the right.
      const Eigen::Vector3d t = res.T_B0_B1.translation() + step.head<3>();
      const Eigen::Quaterniond q =
          (Eigen::Quaterniond(res.T_B0_B1.linear()) * expQuat<double>(step.tail<3>())).normalized();
      res.T_B0_B1 = Eigen::Translation3d(t) * q;
    }
    if (p_.share_track_information) {
      res.information_reuse = informationReuse(terms);
      res.covariance *= res.information_reuse;
    }
  }
  if (static_cast<int>(kfs_.size()) > p_.window_size) marginaliseOldest(terms);
  return res;
}

Matrix6d SlidingWindow::relativeCovariance(const std::vector<Term>& terms,
                                           Eigen::Matrix<double, 6, 1>* step) {
  // Only the landmark terms (reprojection, stereo, LiDAR depth prior) count: the emitted factor
  // must not carry the IMU's information a second time. Their information has a gauge freedom
  // (a rigid motion of the whole window, and the scale too for a monocular window without
  // depth), under which T_i^-1 T_j is invariant; fixing keyframe i (the older of the pair)
  // removes the rigid gauge exactly, and the remaining unobserved directions are bounded by
  // max_output_sigma_* below.
  // The same reduction applied to the visual gradient gives the visual-only Gauss-Newton step
  // from the window's solution (at the visual-only optimum the reduced gradient vanishes):
  // Hj dx_j = -(g_j - H_jl D g_l - H_jo H_oo^+ g_o'), mapped onto T_ij like the information.
  const int nk = static_cast<int>(kfs_.size());
  const int ki = nk - 2, kj = nk - 1;
  std::unordered_map<const double*, std::pair<int, int>> index;
  int dim = 0;
  for (int k = 0; k < nk; ++k) {
    if (k == ki) continue;  // gauge: held fixed
    index[kfs_[k].pose] = {dim, 6};
    dim += 6;
  }
  const int nx = dim;
  std::vector<Term> visual;
  for (const auto& t : terms) {
    if (!t.landmark) continue;
    visual.push_back(t);
    if (!index.count(t.blocks.back())) index[t.blocks.back()] = {dim++, 1};
  }
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  lineariseTerms(visual, index, dim, &H, &g);
  // Schur complement of the landmarks: each residual touches one inverse depth, so H_ll is
  // diagonal; an inverse depth without information is left out (pseudo-inverse).
  const int nl = dim - nx;
  Eigen::MatrixXd Hxx = H.topLeftCorner(nx, nx);
  Eigen::VectorXd gx = g.head(nx);
  if (nl > 0) {
    const Eigen::ArrayXd hll = H.bottomRightCorner(nl, nl).diagonal().array();
    const Eigen::VectorXd d = (hll > 1e-12).select(hll.inverse(), 0.0).matrix();
    const Eigen::MatrixXd HxlD = H.topRightCorner(nx, nl) * d.asDiagonal();
    Hxx.noalias() -= HxlD * H.topRightCorner(nx, nl).transpose();
    gx.noalias() -= HxlD * g.tail(nl);
  }
  // Marginal information of keyframe j: the other free keyframes eliminated by Schur
  // complement (pseudo-inverse: a keyframe may see no landmark at all).
  const int j = (kj > ki ? kj - 1 : kj) * 6;
  Eigen::Matrix<double, 6, 6> Hj = Hxx.block<6, 6>(j, j);
  Eigen::Matrix<double, 6, 1> gj = gx.segment<6>(j);
  const int no = nx - 6;
  if (no > 0) {
    Eigen::MatrixXd Hoo(no, no), Hjo(6, no);
    Eigen::VectorXd go(no);
    std::vector<int> rows;
    for (int r = 0; r < nx; ++r)
      if (r < j || r >= j + 6) rows.push_back(r);
    for (int a2 = 0; a2 < no; ++a2) {
      for (int b2 = 0; b2 < no; ++b2) Hoo(a2, b2) = Hxx(rows[a2], rows[b2]);
      Hjo.col(a2) = Hxx.block<6, 1>(j, rows[a2]);
      go(a2) = gx(rows[a2]);
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (Hoo + Hoo.transpose()));
    const Eigen::VectorXd ev = es.eigenvalues();
    const double floor = 1e-9 * std::max(1.0, ev.maxCoeff());
    const Eigen::VectorXd inv = (ev.array() > floor).select(ev.array().inverse(), 0.0).matrix();
    const Eigen::MatrixXd B = Hjo * es.eigenvectors();
    Hj.noalias() -= B * inv.asDiagonal() * B.transpose();
    gj.noalias() -= B * (inv.asDiagonal() * (es.eigenvectors().transpose() * go));
  }
  Hj = 0.5 * (Hj + Hj.transpose()).eval();
  // T_ij's tangent from keyframe j's (keyframe i fixed): dxi_ij = Jj dxi_j, so the information
  // of T_ij is Jj^-T Hj Jj^-1.
  const Keyframe& a = kfs_[ki];
  const Keyframe& b = kfs_[kj];
  const Eigen::Matrix<double, 6, 12> Jr =
      relativePoseJacobian(pOf(a.pose), qOf(a.pose), pOf(b.pose), qOf(b.pose));
  const Matrix6d Jj_inv = Jr.rightCols<6>().inverse();
  Matrix6d Hrel = Jj_inv.transpose() * Hj * Jj_inv;
  const Eigen::Matrix<double, 6, 1> grel = Jj_inv.transpose() * gj;
  // Bound the unobserved directions: in units of the ceilings (D), every eigenvalue of the
  // information is raised to at least 1, i.e. no direction is less certain than the ceiling.
  Eigen::Matrix<double, 6, 1> dsig;
  dsig << Eigen::Vector3d::Constant(p_.max_output_sigma_translation),
      Eigen::Vector3d::Constant(p_.max_output_sigma_rotation);
  const Matrix6d S = dsig.asDiagonal() * (0.5 * (Hrel + Hrel.transpose())) * dsig.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Matrix6d> e6(S);
  const Eigen::Matrix<double, 6, 1> lam = e6.eigenvalues().array().max(1.0).matrix();
  const Matrix6d Sinv =
      e6.eigenvectors() * lam.cwiseInverse().asDiagonal() * e6.eigenvectors().transpose();
  Matrix6d C = dsig.asDiagonal() * Sinv * dsig.asDiagonal();
  // The step in the same units: (S with the floor) z = -D grel, dxi_ij = D z. Along the
  // unobserved directions the visual gradient vanishes, so the step keeps the window's value.
  *step = -(C * grel);
  return 0.5 * (C + C.transpose());
}

double SlidingWindow::informationReuse(const std::vector<Term>& terms) const {
  double sum = 0;
  int n = 0;
  for (const auto& t : terms) {
    if (!t.visual || t.blocks.size() != 3) continue;  // reprojection terms (anchor, k, rho)
    const auto it = lms_.find(t.landmark);
    if (it == lms_.end()) continue;
    // Keyframes observing the landmark: the anchor and every other observation in the window.
    sum += static_cast<double>(it->second.obs.size());
    ++n;
  }
  return n ? std::max(1.0, sum / n) : 1.0;
}

void SlidingWindow::marginaliseOldest(const std::vector<Term>& all) {
  Keyframe& old = kfs_.front();
  const uint64_t old_uid = old.uid;
  // Dropped: the oldest state and the inverse depths anchored in it.
  std::unordered_map<const double*, std::pair<int, int>> index;
  index[old.pose] = {0, 6};
  index[old.vb] = {6, 9};
  // Membership by address, but the columns in landmark-id order: an address order would make
  // the Schur complement's summation order (and so its last bits) depend on where the heap put
  // the landmarks, which differs between runs (ASLR), and replay would not be bit-repeatable.
  std::vector<std::pair<uint64_t, const double*>> dropped_by_id;
  for (auto& [id, lm] : lms_)
    if (lm.anchor == old_uid && lm.initialised) dropped_by_id.emplace_back(id, &lm.rho);
  std::sort(dropped_by_id.begin(), dropped_by_id.end());
  std::set<const double*> dropped_rho;
  for (const auto& [id, r] : dropped_by_id) dropped_rho.insert(r);
  std::vector<Term> involved;
  for (const auto& t : all) {
    bool touches = false;
    for (double* b : t.blocks)
      if (b == old.pose || b == old.vb || dropped_rho.count(b)) touches = true;
    if (touches) involved.push_back(t);
  }
  // Kept: every other keyframe touched by the involved terms (pose and vb together).
  // Layout: [old (15) | kept keyframes (15 each) | dropped inverse depths (1 each)].
  int dim = 15;
  std::vector<uint64_t> kept;
  for (size_t i = 1; i < kfs_.size(); ++i) {
    bool touched = false;
    for (const auto& t : involved)
      for (double* b : t.blocks)
        if (b == kfs_[i].pose || b == kfs_[i].vb) touched = true;
    if (touched) {
      kept.push_back(kfs_[i].uid);
      index[kfs_[i].pose] = {dim, 6};
      index[kfs_[i].vb] = {dim + 6, 9};
      dim += 15;
    }
  }
  const int nx = dim;
  for (const auto& [id, r] : dropped_by_id) index[r] = {dim++, 1};
  const int nl = dim - nx;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  lineariseTerms(involved, index, dim, &H, &g);
  const int nr = nx - 15;
  if (nr > 0) {
    // 1) The dropped inverse depths: their block is diagonal (one per residual).
    Eigen::MatrixXd Hxx = H.topLeftCorner(nx, nx);
    Eigen::VectorXd gx = g.head(nx);
    if (nl > 0) {
      const Eigen::ArrayXd hll = H.bottomRightCorner(nl, nl).diagonal().array();
      const Eigen::VectorXd d = (hll > 1e-8).select(hll.inverse(), 0.0).matrix();
      const Eigen::MatrixXd HxlD = H.topRightCorner(nx, nl) * d.asDiagonal();
      Hxx.noalias() -= HxlD * H.topRightCorner(nx, nl).transpose();
      gx.noalias() -= HxlD * g.tail(nl);
    }
    // 2) The oldest state (15x15, pseudo-inverse for unobserved directions).
    const Eigen::Matrix<double, 15, 15> Hmm =
        0.5 * (Hxx.topLeftCorner<15, 15>() + Hxx.topLeftCorner<15, 15>().transpose());
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 15, 15>> es(Hmm);
    const Eigen::Matrix<double, 15, 1> ev = es.eigenvalues();
    const Eigen::Matrix<double, 15, 1> inv = (ev.array() > 1e-8).select(ev.cwiseInverse(), 0.0);
    const Eigen::Matrix<double, 15, 15> Hmm_inv =
        es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
    const Eigen::MatrixXd Hrm = Hxx.bottomLeftCorner(nr, 15);
    const Eigen::MatrixXd HrmInv = Hrm * Hmm_inv;
    const Eigen::MatrixXd Hp = Hxx.bottomRightCorner(nr, nr) - HrmInv * Hrm.transpose();
    const Eigen::VectorXd gp = gx.tail(nr) - HrmInv * gx.head<15>();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ep(0.5 * (Hp + Hp.transpose()));
    const Eigen::VectorXd s = ep.eigenvalues().array().max(0.0);
    Eigen::VectorXd sq = Eigen::VectorXd::Zero(nr), sq_inv = Eigen::VectorXd::Zero(nr);
    for (int i = 0; i < nr; ++i)
      if (s(i) > 1e-8) {
        sq(i) = std::sqrt(s(i));
        sq_inv(i) = 1.0 / sq(i);
      }
    MarginalPrior mp;
    mp.kfs = kept;
    mp.J = sq.asDiagonal() * ep.eigenvectors().transpose();
    mp.r0 = sq_inv.asDiagonal() * ep.eigenvectors().transpose() * gp;
    for (uint64_t uid : kept) {
      const Keyframe* k = find(uid);
      mp.x0.insert(mp.x0.end(), k->pose, k->pose + 7);
      mp.x0.insert(mp.x0.end(), k->vb, k->vb + 9);
    }
    prior_ = mp;
  } else {
    prior_.reset();
  }
  // Re-anchor the landmarks of the dropped keyframe in their next observing keyframe.
  const Eigen::Isometry3d T_W_C_old = Eigen::Translation3d(pOf(old.pose)) * qOf(old.pose) * T_B_C0_;
  for (auto it = lms_.begin(); it != lms_.end();) {
    Landmark& lm = it->second;
    lm.obs.erase(old_uid);
    if (lm.anchor != old_uid) {
      ++it;
      continue;
    }
    if (lm.obs.empty()) {
      it = lms_.erase(it);
      continue;
    }
    const uint64_t new_anchor = lm.obs.begin()->first;
    const Keyframe* k = find(new_anchor);
    const Eigen::Vector2d m_new = lm.obs.begin()->second;
    const Eigen::Vector3d p_W =
        T_W_C_old * (Eigen::Vector3d(lm.m_anchor.x(), lm.m_anchor.y(), 1.0) / lm.rho);
    lm.obs.erase(lm.obs.begin());
    lm.anchor = new_anchor;
    lm.m_anchor = m_new;
    lm.stereo = false;  // the stereo view belonged to the old anchor
    lm.depth_prior = false;
    if (lm.initialised && k) {
      const Eigen::Isometry3d T_W_C = Eigen::Translation3d(pOf(k->pose)) * qOf(k->pose) * T_B_C0_;
      const double z = (T_W_C.inverse() * p_W).z();
      if (z > p_.min_depth && z < p_.max_depth)
        lm.rho = 1.0 / z;
      else
        lm.initialised = false;
    }
    ++it;
  }
  kfs_.pop_front();
  // The new oldest keyframe's vb prior is now carried by the marginalisation prior.
  if (prior_) kfs_.front().vb_prior = false;
}

void SlidingWindow::lineariseTerms(
    const std::vector<Term>& terms,
    const std::unordered_map<const double*, std::pair<int, int>>& index, int dim,
    Eigen::MatrixXd* H, Eigen::VectorXd* g) {
  std::vector<std::shared_ptr<ceres::CostFunction>> costs;
  std::vector<std::shared_ptr<ceres::LossFunction>> losses;
  std::vector<std::vector<double*>> blocks;
  for (const auto& t : terms) {
    costs.push_back(t.cost);
    losses.push_back(t.loss);
    blocks.push_back(t.blocks);
  }
  linearise(costs, losses, blocks, index, dim, H, g);
}

}  // namespace superodom::visual
