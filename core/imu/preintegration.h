// IMU preintegration on manifold (Forster et al. 2015, Sec. V; paper Sec. IV-A eq. (2)).
//
// Between two keyframes i and j the IMU samples are summarised by the deltas, expressed in the
// body frame at t_i and WITHOUT gravity:
//   alpha = delta p_ij, gamma = delta R_ij, beta = delta v_ij, so that
//   p_j = p_i + v_i dt + 1/2 g_W dt^2 + R_i alpha,  v_j = v_i + g_W dt + R_i beta,  R_j = R_i
//   gamma.
// The 9x9 covariance is over [d_alpha, d_gamma (right perturbation theta), d_beta] (the order of
// the SDK's sod_imu_delta) and the bias Jacobians give the first-order correction of Forster
// eq. (44), so a small bias change does not require re-integration.
//
// Discretisation (documented choice): one integrate(dt, acc, gyro) call integrates over dt with
// the given measurement held constant (bias-corrected). Within the step the rotation is
// integrated exactly (R_{k+1} = R_k Exp(w dt)) and the world-rotated acceleration is the average
// of its values at both ends of the step (trapezoid / midpoint rule), which makes the position
// and velocity deltas second-order accurate when the body rotates. integrateSamples() feeds the
// step with the mean of two consecutive samples, i.e. the usual midpoint scheme of VINS-Mono.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "core/config/deployment.h"
#include "core/imu/nav_state.h"

namespace superodom {

class ImuPreintegration {
 public:
  using Matrix9d = Eigen::Matrix<double, 9, 9>;

  // bias_a [m/s^2], bias_g [rad/s]: the linearisation point of the bias. noise: continuous-time
  // densities (Kalibr convention). Throws std::invalid_argument on negative noise values.
  ImuPreintegration(const Eigen::Vector3d& bias_a, const Eigen::Vector3d& bias_g,
                    const ImuNoise& noise);

  // Integrates one step of length dt [s] with a constant specific force acc [m/s^2] and angular
  // rate gyro [rad/s] (both raw, in B; the bias is subtracted here). The step is stored for
  // repropagate(). Throws std::invalid_argument when dt is not finite and > 0 or when a
  // measurement is not finite.
  void integrate(double dt, const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro);

  // Integrates exactly over [t0, t1] [ns] using time-stamped samples (sorted by t, covering
  // [t0, t1]). Measurements at t0 and t1 are interpolated linearly between the neighbouring
  // samples; each sub-interval uses the mean of its two end measurements (midpoint rule).
  // Throws std::invalid_argument when the samples do not cover the interval or t1 <= t0.
  void integrateSamples(const std::vector<ImuSample>& samples, int64_t t0, int64_t t1);

  // Builder: a new preintegration over [t0, t1] (see integrateSamples).
  static ImuPreintegration fromSamples(const std::vector<ImuSample>& samples, int64_t t0,
                                       int64_t t1, const Eigen::Vector3d& bias_a,
                                       const Eigen::Vector3d& bias_g, const ImuNoise& noise);

  // Re-integrates every stored step with a new linearisation bias (resets Jacobians and
  // covariance).
  void repropagate(const Eigen::Vector3d& bias_a, const Eigen::Vector3d& bias_g);

  double deltaTime() const { return dt_sum_; }  // [s]
  const Eigen::Vector3d& alpha() const { return alpha_; }
  const Eigen::Quaterniond& gamma() const { return gamma_; }
  const Eigen::Vector3d& beta() const { return beta_; }
  const Matrix9d& covariance() const { return cov_; }

  const Eigen::Matrix3d& dAlphaDba() const { return dalpha_dba_; }
  const Eigen::Matrix3d& dAlphaDbg() const { return dalpha_dbg_; }
  const Eigen::Matrix3d& dBetaDba() const { return dbeta_dba_; }
  const Eigen::Matrix3d& dBetaDbg() const { return dbeta_dbg_; }
  // In the tangent space of gamma: gamma(bg) ~ gamma * Exp(dGammaDbg * (bg - biasG())).
  const Eigen::Matrix3d& dGammaDbg() const { return dgamma_dbg_; }

  const Eigen::Vector3d& biasA() const { return bias_a_; }
  const Eigen::Vector3d& biasG() const { return bias_g_; }
  const ImuNoise& noise() const { return noise_; }
  size_t numSteps() const { return steps_.size(); }

  // First-order bias-corrected deltas (Forster eq. 44).
  Eigen::Vector3d correctedAlpha(const Eigen::Vector3d& ba, const Eigen::Vector3d& bg) const;
  Eigen::Vector3d correctedBeta(const Eigen::Vector3d& ba, const Eigen::Vector3d& bg) const;
  Eigen::Quaterniond correctedGamma(const Eigen::Vector3d& bg) const;

  // Predicts the state at t_i + dt from the state at t_i with the bias-corrected deltas and
  // gravity g_W (e.g. (0,0,-9.81)). The biases are carried over unchanged and t advances by the
  // rounded deltaTime().
  NavState predict(const NavState& x_i, const Eigen::Vector3d& g_W) const;

 private:
  struct Step {
    double dt;
    Eigen::Vector3d acc, gyro;
  };
  void reset();
  void propagateStep(double dt, const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro);

  Eigen::Vector3d bias_a_, bias_g_;
  ImuNoise noise_;
  double dt_sum_ = 0.0;
  Eigen::Vector3d alpha_, beta_;
  Eigen::Quaterniond gamma_;
  Matrix9d cov_;
  Eigen::Matrix3d dalpha_dba_, dalpha_dbg_, dbeta_dba_, dbeta_dbg_, dgamma_dbg_;
  std::vector<Step> steps_;
};

}  // namespace superodom
