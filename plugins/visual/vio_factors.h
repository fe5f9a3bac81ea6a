// Residuals of the visual-inertial sliding window (paper sec. IV-C, eq. (3)-(5)): reprojection
// with inverse depth anchored in the first observing keyframe, stereo reprojection inside the
// anchor keyframe, a depth prior (LiDAR), the IMU preintegration residual (Forster et al. 2015,
// eq. (45)) and the IMU odometry's pose prior E_imuodom^prior. All are Ceres AutoDiff functors.
//
// Parameter blocks: pose[7] = (p_W_B [m], q_W_B (x,y,z,w)) on PoseManifold (tangent
// [dp_W, dtheta_B], right perturbation); vb[9] = (v_W [m/s], b_a [m/s^2], b_g [rad/s]);
// rho[1] = inverse depth of a landmark along its anchor ray [1/m].
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "so3.h"

namespace superodom::visual {

// p + dp, q * Exp(dtheta): the SDK's right perturbation, tangent order [dp, dtheta].
class PoseManifold : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;  // 7x6 row-major
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;  // 6x7 row-major
};

template <typename T>
struct PoseView {
  Eigen::Map<const Eigen::Matrix<T, 3, 1>> p;
  Eigen::Map<const Eigen::Quaternion<T>> q;
  explicit PoseView(const T* x) : p(x), q(x + 3) {}
};

// Reprojection of a landmark anchored in keyframe a (ray m_a in camera Ca, inverse depth rho)
// into keyframe k's camera Ck, compared with the measured undistorted coordinates m_k; residual
// in normalised-plane units scaled by focal / sigma_px (i.e. whitened pixels).
struct ReprojectionFactor {
  ReprojectionFactor(const Eigen::Vector2d& m_a, const Eigen::Vector2d& m_k,
                     const Eigen::Isometry3d& T_B_Ca, const Eigen::Isometry3d& T_B_Ck,
                     double sqrt_info)
      : m_a_(m_a), m_k_(m_k), T_B_Ca_(T_B_Ca), T_B_Ck_(T_B_Ck), w_(sqrt_info) {}

  template <typename T>
  bool operator()(const T* pose_a, const T* pose_k, const T* rho, T* r) const {
    const PoseView<T> A(pose_a), K(pose_k);
    const Eigen::Matrix<T, 3, 1> p_Ca =
        Eigen::Matrix<T, 3, 1>(T(m_a_.x()), T(m_a_.y()), T(1)) / rho[0];
    const Eigen::Matrix<T, 3, 1> p_Ba =
        T_B_Ca_.linear().cast<T>() * p_Ca + T_B_Ca_.translation().cast<T>();
    const Eigen::Matrix<T, 3, 1> p_W = A.q * p_Ba + A.p;
    const Eigen::Matrix<T, 3, 1> p_Bk = K.q.conjugate() * (p_W - K.p);
    const Eigen::Matrix<T, 3, 1> p_Ck =
        T_B_Ck_.linear().transpose().cast<T>() * (p_Bk - T_B_Ck_.translation().cast<T>());
    r[0] = T(w_) * (p_Ck.x() / p_Ck.z() - T(m_k_.x()));
    r[1] = T(w_) * (p_Ck.y() / p_Ck.z() - T(m_k_.y()));
    return true;
  }

  // The analytic ReprojectionCost (the templated operator above is its reference).
  static ceres::CostFunction* create(const Eigen::Vector2d& m_a, const Eigen::Vector2d& m_k,
                                     const Eigen::Isometry3d& T_B_Ca,
                                     const Eigen::Isometry3d& T_B_Ck, double sqrt_info);

  Eigen::Vector2d m_a_, m_k_;
  Eigen::Isometry3d T_B_Ca_, T_B_Ck_;
  double w_;
};

// ReprojectionFactor with analytic Jacobians (the back end's hot path: ~1000 residuals per
// solve). Derivation in the tangent [dp_W, dtheta_B] of each pose, with f = R_B_Ca m_a / rho +
// t_B_Ca, p_W = R_a f + p_a, p_Bk = R_k^T (p_W - p_k), p_Ck = R_B_Ck^T (p_Bk - t_B_Ck):
//   d p_Ck / d dp_a = R_Ck_B R_k^T,      d p_Ck / d dtheta_a = -R_Ck_B R_k^T R_a [f]x,
//   d p_Ck / d dp_k = -R_Ck_B R_k^T,     d p_Ck / d dtheta_k = R_Ck_B [p_Bk]x,
//   d p_Ck / d rho  = -R_Ck_B R_k^T R_a R_B_Ca m_a / rho^2,
// chained with the pinhole projection d(x/z, y/z)/d p = [1 0 -x/z; 0 1 -y/z] / z. Ceres wants
// Jacobians over the 7 ambient pose parameters; the tangent Jacobian J_t is lifted to
// J_t * PlusJacobian^+ (= [J_dp, 4 J_dtheta P_q^T] for a unit quaternion), so that Ceres'
// J * PlusJacobian reproduces J_t exactly.
class ReprojectionCost : public ceres::SizedCostFunction<2, 7, 7, 1> {
 public:
  ReprojectionCost(const Eigen::Vector2d& m_a, const Eigen::Vector2d& m_k,
                   const Eigen::Isometry3d& T_B_Ca, const Eigen::Isometry3d& T_B_Ck,
                   double sqrt_info);
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override;
  // Jacobians in the tangent spaces (2x6, 2x6, 2x1) at x; residual in r. For tests and for the
  // linearisation of the window.
  bool evaluateTangent(double const* const* x, double* r, Eigen::Matrix<double, 2, 6>* J_a,
                       Eigen::Matrix<double, 2, 6>* J_k, Eigen::Vector2d* J_rho) const;

 private:
  Eigen::Vector3d ray_a_B_;  // R_B_Ca * [m_a; 1]
  Eigen::Vector3d t_B_Ca_;
  Eigen::Matrix3d R_Ck_B_;
  Eigen::Vector3d t_B_Ck_;
  Eigen::Vector2d m_k_;
  double w_;
};

// The second view of a stereo pair in the anchor keyframe: depends on rho only.
struct StereoAnchorFactor {
  StereoAnchorFactor(const Eigen::Vector2d& m0, const Eigen::Vector2d& m1,
                     const Eigen::Isometry3d& T_C1_C0, double sqrt_info)
      : m0_(m0), m1_(m1), T_C1_C0_(T_C1_C0), w_(sqrt_info) {}
  template <typename T>
  bool operator()(const T* rho, T* r) const {
    const Eigen::Matrix<T, 3, 1> p0 = Eigen::Matrix<T, 3, 1>(T(m0_.x()), T(m0_.y()), T(1)) / rho[0];
    const Eigen::Matrix<T, 3, 1> p1 =
        T_C1_C0_.linear().cast<T>() * p0 + T_C1_C0_.translation().cast<T>();
    r[0] = T(w_) * (p1.x() / p1.z() - T(m1_.x()));
    r[1] = T(w_) * (p1.y() / p1.z() - T(m1_.y()));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector2d& m0, const Eigen::Vector2d& m1,
                                     const Eigen::Isometry3d& T_C1_C0, double sqrt_info) {
    return new ceres::AutoDiffCostFunction<StereoAnchorFactor, 2, 1>(
        new StereoAnchorFactor(m0, m1, T_C1_C0, sqrt_info));
  }
  Eigen::Vector2d m0_, m1_;
  Eigen::Isometry3d T_C1_C0_;
  double w_;
};

// Depth prior on the inverse depth, e.g. from the LiDAR depth map: (rho - rho0) / sigma_rho.
struct InverseDepthPriorFactor {
  InverseDepthPriorFactor(double rho0, double sigma_rho) : rho0_(rho0), w_(1.0 / sigma_rho) {}
  template <typename T>
  bool operator()(const T* rho, T* r) const {
    r[0] = T(w_) * (rho[0] - T(rho0_));
    return true;
  }
  static ceres::CostFunction* create(double rho0, double sigma_rho) {
    return new ceres::AutoDiffCostFunction<InverseDepthPriorFactor, 1, 1>(
        new InverseDepthPriorFactor(rho0, sigma_rho));
  }
  double rho0_, w_;
};

// Preintegrated IMU measurement between keyframes i and j (all in double, from sod_imu_delta).
struct ImuDelta {
  double dt = 0;  // [s]
  Eigen::Vector3d alpha, beta, gravity_W, bias_a, bias_g;
  Eigen::Quaterniond gamma;
  Eigen::Matrix<double, 9, 9> covariance;  // [alpha, gamma, beta]
  Eigen::Matrix3d dalpha_dba, dalpha_dbg, dbeta_dba, dbeta_dbg, dgamma_dbg;
};

// r = [r_p, r_theta, r_v, r_ba, r_bg] (Forster eq. (45) with the first-order bias correction of
// eq. (44)), whitened by the preintegration covariance and the bias random walk over dt.
struct ImuFactor {
  ImuFactor(const ImuDelta& d, double acc_random_walk, double gyro_random_walk);

  template <typename T>
  bool operator()(const T* pose_i, const T* vb_i, const T* pose_j, const T* vb_j, T* res) const {
    using V3 = Eigen::Matrix<T, 3, 1>;
    const PoseView<T> I(pose_i), J(pose_j);
    const Eigen::Map<const V3> v_i(vb_i), ba_i(vb_i + 3), bg_i(vb_i + 6);
    const Eigen::Map<const V3> v_j(vb_j), ba_j(vb_j + 3), bg_j(vb_j + 6);
    const V3 dba = ba_i - d_.bias_a.cast<T>(), dbg = bg_i - d_.bias_g.cast<T>();
    const V3 alpha =
        d_.alpha.cast<T>() + d_.dalpha_dba.cast<T>() * dba + d_.dalpha_dbg.cast<T>() * dbg;
    const V3 beta = d_.beta.cast<T>() + d_.dbeta_dba.cast<T>() * dba + d_.dbeta_dbg.cast<T>() * dbg;
    const Eigen::Quaternion<T> gamma =
        d_.gamma.cast<T>() * expQuat<T>(V3(d_.dgamma_dbg.cast<T>() * dbg));
    const T dt = T(d_.dt);
    const V3 g = d_.gravity_W.cast<T>();
    Eigen::Matrix<T, 15, 1> r;
    const Eigen::Quaternion<T> qi_inv = I.q.conjugate();
    r.template segment<3>(0) = qi_inv * (J.p - I.p - v_i * dt - T(0.5) * g * dt * dt) - alpha;
    r.template segment<3>(3) = logQuat<T>(gamma.conjugate() * qi_inv * J.q);
    r.template segment<3>(6) = qi_inv * (v_j - v_i - g * dt) - beta;
    r.template segment<3>(9) = ba_j - ba_i;
    r.template segment<3>(12) = bg_j - bg_i;
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(res);
    out = sqrt_info_.cast<T>() * r;
    return true;
  }

  static ceres::CostFunction* create(const ImuDelta& d, double acc_rw, double gyro_rw) {
    return new ceres::AutoDiffCostFunction<ImuFactor, 15, 7, 9, 7, 9>(
        new ImuFactor(d, acc_rw, gyro_rw));
  }

  ImuDelta d_;
  Eigen::Matrix<double, 15, 15> sqrt_info_;
};

// E_imuodom^prior: the IMU odometry's predicted pose with its covariance over [dp_W, dtheta_B].
struct PosePriorFactor {
  PosePriorFactor(const Eigen::Vector3d& p, const Eigen::Quaterniond& q,
                  const Eigen::Matrix<double, 6, 6>& covariance);
  template <typename T>
  bool operator()(const T* pose, T* res) const {
    const PoseView<T> X(pose);
    Eigen::Matrix<T, 6, 1> r;
    r.template head<3>() = X.p - p_.cast<T>();
    r.template tail<3>() = logQuat<T>(q_.conjugate().cast<T>() * X.q);
    Eigen::Map<Eigen::Matrix<T, 6, 1>> out(res);
    out = sqrt_info_.cast<T>() * r;
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& p, const Eigen::Quaterniond& q,
                                     const Eigen::Matrix<double, 6, 6>& cov) {
    return new ceres::AutoDiffCostFunction<PosePriorFactor, 6, 7>(new PosePriorFactor(p, q, cov));
  }
  Eigen::Vector3d p_;
  Eigen::Quaterniond q_;
  Eigen::Matrix<double, 6, 6> sqrt_info_;
};

// Prior on velocity and biases (first keyframe of a window without a marginalisation prior).
struct VelocityBiasPriorFactor {
  VelocityBiasPriorFactor(const Eigen::Matrix<double, 9, 1>& vb0,
                          const Eigen::Matrix<double, 9, 9>& covariance);
  template <typename T>
  bool operator()(const T* vb, T* res) const {
    Eigen::Map<const Eigen::Matrix<T, 9, 1>> x(vb);
    Eigen::Map<Eigen::Matrix<T, 9, 1>> out(res);
    out = sqrt_info_.cast<T>() * (x - vb0_.cast<T>());
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Matrix<double, 9, 1>& vb0,
                                     const Eigen::Matrix<double, 9, 9>& cov) {
    return new ceres::AutoDiffCostFunction<VelocityBiasPriorFactor, 9, 9>(
        new VelocityBiasPriorFactor(vb0, cov));
  }
  Eigen::Matrix<double, 9, 1> vb0_;
  Eigen::Matrix<double, 9, 9> sqrt_info_;
};

// Upper-triangular square root of the information: S^T S = covariance^-1. Throws
// std::invalid_argument (with `what`) when the covariance is not symmetric positive definite.
Eigen::MatrixXd sqrtInformation(const Eigen::MatrixXd& covariance, const char* what);

// Jacobian of T_ij = T_i^-1 T_j (tangent [dp_Bi, dtheta]) with respect to the tangents of T_i
// and T_j on PoseManifold: 6x12, columns [dp_i, dtheta_i, dp_j, dtheta_j].
Eigen::Matrix<double, 6, 12> relativePoseJacobian(const Eigen::Vector3d& p_i,
                                                  const Eigen::Quaterniond& q_i,
                                                  const Eigen::Vector3d& p_j,
                                                  const Eigen::Quaterniond& q_j);

}  // namespace superodom::visual
