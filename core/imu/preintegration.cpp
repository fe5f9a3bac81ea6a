#include "core/imu/preintegration.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/imu/so3.h"

namespace superodom {

namespace {

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

void checkNoise(const ImuNoise& n, const char* where) {
  if (!(n.acc_noise_density >= 0) || !(n.gyro_noise_density >= 0) || !(n.acc_random_walk >= 0) ||
      !(n.gyro_random_walk >= 0)) {
    throw std::invalid_argument(std::string(where) +
                                ": IMU noise densities and random walks must be >= 0");
  }
}

// Linear interpolation of a sample at t between a (t_a <= t) and b (t <= t_b).
ImuSample interpolate(const ImuSample& a, const ImuSample& b, int64_t t) {
  ImuSample s;
  s.t = t;
  if (b.t == a.t) {
    s.acc = a.acc;
    s.gyro = a.gyro;
    return s;
  }
  const double u = static_cast<double>(t - a.t) / static_cast<double>(b.t - a.t);
  s.acc = (1.0 - u) * a.acc + u * b.acc;
  s.gyro = (1.0 - u) * a.gyro + u * b.gyro;
  return s;
}

}  // namespace

ImuPreintegration::ImuPreintegration(const Eigen::Vector3d& bias_a, const Eigen::Vector3d& bias_g,
                                     const ImuNoise& noise)
    : bias_a_(bias_a), bias_g_(bias_g), noise_(noise) {
  checkNoise(noise, "ImuPreintegration");
  if (!finite(bias_a) || !finite(bias_g)) {
    throw std::invalid_argument("ImuPreintegration: bias is not finite");
  }
  reset();
}

void ImuPreintegration::reset() {
  dt_sum_ = 0.0;
  alpha_.setZero();
  beta_.setZero();
  gamma_.setIdentity();
  cov_.setZero();
  dalpha_dba_.setZero();
  dalpha_dbg_.setZero();
  dbeta_dba_.setZero();
  dbeta_dbg_.setZero();
  dgamma_dbg_.setZero();
}

void ImuPreintegration::integrate(double dt, const Eigen::Vector3d& acc,
                                  const Eigen::Vector3d& gyro) {
  if (!(dt > 0.0) || !std::isfinite(dt)) {
    throw std::invalid_argument("ImuPreintegration::integrate: dt must be finite and > 0, got " +
                                std::to_string(dt));
  }
  if (!finite(acc) || !finite(gyro)) {
    throw std::invalid_argument("ImuPreintegration::integrate: non-finite IMU measurement");
  }
  steps_.push_back({dt, acc, gyro});
  propagateStep(dt, acc, gyro);
}

void ImuPreintegration::propagateStep(double dt, const Eigen::Vector3d& acc,
                                      const Eigen::Vector3d& gyro) {
  using so3::hat;
  const Eigen::Vector3d a = acc - bias_a_;   // bias-corrected specific force in B
  const Eigen::Vector3d w = gyro - bias_g_;  // bias-corrected angular rate in B
  const Eigen::Vector3d phi = w * dt;
  const Eigen::Quaterniond dq = so3::expQuat(phi);
  const Eigen::Matrix3d dR = dq.toRotationMatrix();
  const Eigen::Matrix3d D = dR.transpose();  // d(theta_{k+1}) / d(theta_k)
  const Eigen::Matrix3d Jr_dt = so3::Jr(phi) * dt;

  const Eigen::Matrix3d R0 = gamma_.toRotationMatrix();
  const Eigen::Matrix3d R1 = R0 * dR;
  const Eigen::Matrix3d a_hat = hat(a);
  // Trapezoid rule on the rotated specific force over the step.
  const Eigen::Vector3d a_mid = 0.5 * (R0 * a + R1 * a);

  // Error-state linearisation of a_mid (derivation: R_true = R Exp(theta), a_true = a - dba - n_a):
  //   d a_mid = A_t theta_k + B_a (dba + n_a) + B_g (dbg + n_g).
  const Eigen::Matrix3d R1_ahat = R1 * a_hat;
  const Eigen::Matrix3d A_t = -0.5 * (R0 * a_hat + R1_ahat * D);
  const Eigen::Matrix3d B_a = -0.5 * (R0 + R1);
  const Eigen::Matrix3d B_g = 0.5 * R1_ahat * Jr_dt;
  const double half_dt2 = 0.5 * dt * dt;

  // Bias Jacobians (Forster Appendix B, adapted to the trapezoid rule); use the old
  // dgamma_dbg_ in the alpha/beta terms because a_mid depends on theta_k.
  const Eigen::Matrix3d At_Jg = A_t * dgamma_dbg_ + B_g;
  dalpha_dba_ += dt * dbeta_dba_ + half_dt2 * B_a;
  dalpha_dbg_ += dt * dbeta_dbg_ + half_dt2 * At_Jg;
  dbeta_dba_ += dt * B_a;
  dbeta_dbg_ += dt * At_Jg;
  dgamma_dbg_ = D * dgamma_dbg_ - Jr_dt;

  // Covariance: P' = F P F^T + G Q G^T over [alpha, theta, beta] with the block-sparse
  //   F = [I  C1  dt I; 0  D  0; 0  C2  I],  C1 = dt^2/2 A_t,  C2 = dt A_t,
  // applied block-wise (about a third of the dense 9x9 products; this runs per IMU sample).
  const Eigen::Matrix3d C1 = half_dt2 * A_t;
  const Eigen::Matrix3d C2 = dt * A_t;
  Eigen::Matrix<double, 9, 9> M;  // F P
  M.middleRows<3>(0) = cov_.middleRows<3>(0) + dt * cov_.middleRows<3>(6);
  M.middleRows<3>(0).noalias() += C1 * cov_.middleRows<3>(3);
  M.middleRows<3>(3).noalias() = D * cov_.middleRows<3>(3);
  M.middleRows<3>(6) = cov_.middleRows<3>(6);
  M.middleRows<3>(6).noalias() += C2 * cov_.middleRows<3>(3);
  Matrix9d cov_new;  // M F^T
  cov_new.middleCols<3>(0) = M.middleCols<3>(0) + dt * M.middleCols<3>(6);
  cov_new.middleCols<3>(0).noalias() += M.middleCols<3>(3) * C1.transpose();
  cov_new.middleCols<3>(3).noalias() = M.middleCols<3>(3) * D.transpose();
  cov_new.middleCols<3>(6) = M.middleCols<3>(6);
  cov_new.middleCols<3>(6).noalias() += M.middleCols<3>(3) * C2.transpose();
  // Noise input G (rows alpha, theta, beta; columns n_a, n_g).
  Eigen::Matrix<double, 9, 6> G;
  G.block<3, 3>(0, 0) = half_dt2 * B_a;
  G.block<3, 3>(0, 3) = half_dt2 * B_g;
  G.block<3, 3>(3, 0).setZero();
  G.block<3, 3>(3, 3) = -Jr_dt;
  G.block<3, 3>(6, 0) = dt * B_a;
  G.block<3, 3>(6, 3) = dt * B_g;
  // Discrete measurement noise: a continuous white noise of density sigma [unit/sqrt(Hz)]
  // averaged over dt has variance sigma^2 / dt.
  const double var_a = noise_.acc_noise_density * noise_.acc_noise_density / dt;
  const double var_g = noise_.gyro_noise_density * noise_.gyro_noise_density / dt;
  Eigen::Matrix<double, 9, 6> GQ = G;
  GQ.leftCols<3>() *= var_a;
  GQ.rightCols<3>() *= var_g;
  cov_new.noalias() += GQ * G.transpose();
  cov_ = 0.5 * (cov_new + cov_new.transpose());

  // Mean propagation (alpha with the old beta, as the exact double integral of a_mid).
  alpha_ += beta_ * dt + half_dt2 * a_mid;
  beta_ += a_mid * dt;
  gamma_ = (gamma_ * dq).normalized();
  dt_sum_ += dt;
}

void ImuPreintegration::integrateSamples(const std::vector<ImuSample>& samples, int64_t t0,
                                         int64_t t1) {
  if (t1 <= t0) {
    throw std::invalid_argument("ImuPreintegration::integrateSamples: t1 (" + std::to_string(t1) +
                                ") must be after t0 (" + std::to_string(t0) + ")");
  }
  if (samples.empty() || samples.front().t > t0 || samples.back().t < t1) {
    throw std::invalid_argument("ImuPreintegration::integrateSamples: samples do not cover [" +
                                std::to_string(t0) + ", " + std::to_string(t1) + "] ns" +
                                (samples.empty()
                                     ? std::string(" (no samples)")
                                     : " (they span [" + std::to_string(samples.front().t) + ", " +
                                           std::to_string(samples.back().t) + "])"));
  }
  // k: first sample with t > t0; it exists because back().t >= t1 > t0, and k >= 1 because
  // front().t <= t0.
  size_t k = 0;
  while (samples[k].t <= t0) ++k;
  ImuSample prev = interpolate(samples[k - 1], samples[k], t0);
  for (; samples[k].t < t1; ++k) {
    if (samples[k].t < prev.t) {
      throw std::invalid_argument("ImuPreintegration::integrateSamples: samples not sorted by t");
    }
    if (samples[k].t == prev.t) continue;
    const double dt = 1e-9 * static_cast<double>(samples[k].t - prev.t);
    integrate(dt, 0.5 * (prev.acc + samples[k].acc), 0.5 * (prev.gyro + samples[k].gyro));
    prev = samples[k];
  }
  // samples[k-1].t < t1 <= samples[k].t: interpolate the measurement at t1.
  const ImuSample end = interpolate(samples[k - 1], samples[k], t1);
  const double dt = 1e-9 * static_cast<double>(t1 - prev.t);
  if (dt > 0.0) integrate(dt, 0.5 * (prev.acc + end.acc), 0.5 * (prev.gyro + end.gyro));
}

ImuPreintegration ImuPreintegration::fromSamples(const std::vector<ImuSample>& samples, int64_t t0,
                                                 int64_t t1, const Eigen::Vector3d& bias_a,
                                                 const Eigen::Vector3d& bias_g,
                                                 const ImuNoise& noise) {
  ImuPreintegration p(bias_a, bias_g, noise);
  p.integrateSamples(samples, t0, t1);
  return p;
}

void ImuPreintegration::repropagate(const Eigen::Vector3d& bias_a, const Eigen::Vector3d& bias_g) {
  if (!finite(bias_a) || !finite(bias_g)) {
    throw std::invalid_argument("ImuPreintegration::repropagate: bias is not finite");
  }
  bias_a_ = bias_a;
  bias_g_ = bias_g;
  reset();
  for (const Step& s : steps_) propagateStep(s.dt, s.acc, s.gyro);
}

Eigen::Vector3d ImuPreintegration::correctedAlpha(const Eigen::Vector3d& ba,
                                                  const Eigen::Vector3d& bg) const {
  return alpha_ + dalpha_dba_ * (ba - bias_a_) + dalpha_dbg_ * (bg - bias_g_);
}

Eigen::Vector3d ImuPreintegration::correctedBeta(const Eigen::Vector3d& ba,
                                                 const Eigen::Vector3d& bg) const {
  return beta_ + dbeta_dba_ * (ba - bias_a_) + dbeta_dbg_ * (bg - bias_g_);
}

Eigen::Quaterniond ImuPreintegration::correctedGamma(const Eigen::Vector3d& bg) const {
  const Eigen::Vector3d dtheta = dgamma_dbg_ * (bg - bias_g_);
  return (gamma_ * so3::expQuat(dtheta)).normalized();
}

NavState ImuPreintegration::predict(const NavState& x_i, const Eigen::Vector3d& g_W) const {
  NavState x = x_i;
  const double dt = dt_sum_;
  const Eigen::Matrix3d R_i = x_i.q_WB.toRotationMatrix();
  x.p_W = x_i.p_W + x_i.v_W * dt + 0.5 * g_W * dt * dt + R_i * correctedAlpha(x_i.b_a, x_i.b_g);
  x.v_W = x_i.v_W + g_W * dt + R_i * correctedBeta(x_i.b_a, x_i.b_g);
  x.q_WB = (x_i.q_WB * correctedGamma(x_i.b_g)).normalized();
  x.t = x_i.t + static_cast<int64_t>(std::llround(dt * 1e9));
  return x;
}

}  // namespace superodom
