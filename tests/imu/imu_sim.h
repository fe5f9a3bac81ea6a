// Test-only simulator: a smooth closed-form trajectory of B in W and its ideal IMU readings.
// Orientation R_WB(t) = Exp(phi(t)); the body rate follows from d/dt Exp(phi) = Exp(phi)[Jr(phi)
// phi_dot]x, so omega_B = Jr(phi) phi_dot exactly, and the specific force is
// a_B = R_WB^T (p_ddot_W - g_W).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "core/config/deployment.h"
#include "core/imu/nav_state.h"
#include "core/imu/so3.h"

namespace superodom::test {

// The ADIS16448 noise of EuRoC's imu0/sensor.yaml (Kalibr convention).
inline ImuNoise eurocNoise() {
  ImuNoise n;
  n.gyro_noise_density = 1.6968e-04;
  n.gyro_random_walk = 1.9393e-05;
  n.acc_noise_density = 2.0e-3;
  n.acc_random_walk = 3.0e-3;
  return n;
}

struct SimTrajectory {
  double gravity = 9.81;
  // Position: p(t) = c + A .* sin(w .* t + ph) (per axis), orientation phi(t) = B .* sin(u .* t).
  Eigen::Vector3d c{0.0, 0.0, 1.0}, A{2.0, 1.5, 0.3}, w{0.5, 0.7, 0.9}, ph{0.0, 1.0, 0.5};
  Eigen::Vector3d B{0.3, 0.2, 0.8}, u{0.6, 0.8, 0.3};

  Eigen::Vector3d gW() const { return Eigen::Vector3d(0, 0, -gravity); }
  Eigen::Vector3d p(double t) const {
    return c + A.cwiseProduct((w * t + ph).array().sin().matrix());
  }
  Eigen::Vector3d v(double t) const {
    return A.cwiseProduct(w).cwiseProduct((w * t + ph).array().cos().matrix());
  }
  Eigen::Vector3d a(double t) const {
    return -A.cwiseProduct(w.cwiseAbs2()).cwiseProduct((w * t + ph).array().sin().matrix());
  }
  Eigen::Vector3d phi(double t) const { return B.cwiseProduct((u * t).array().sin().matrix()); }
  Eigen::Vector3d phiDot(double t) const {
    return B.cwiseProduct(u).cwiseProduct((u * t).array().cos().matrix());
  }
  Eigen::Quaterniond q(double t) const { return so3::expQuat(phi(t)); }
  Eigen::Vector3d omegaB(double t) const { return so3::Jr(phi(t)) * phiDot(t); }
  Eigen::Vector3d accB(double t) const { return q(t).inverse() * (a(t) - gW()); }

  NavState state(int64_t t_ns, const Eigen::Vector3d& ba = Eigen::Vector3d::Zero(),
                 const Eigen::Vector3d& bg = Eigen::Vector3d::Zero()) const {
    const double t = 1e-9 * static_cast<double>(t_ns);
    NavState x;
    x.t = t_ns;
    x.p_W = p(t);
    x.q_WB = q(t);
    x.v_W = v(t);
    x.b_a = ba;
    x.b_g = bg;
    return x;
  }
};

// Noisy IMU samples at rate_hz over [0, duration] with constant biases plus random walk.
// Returns the samples and (optionally) the true bias at each sample.
struct SimImu {
  std::vector<ImuSample> samples;
  std::vector<Eigen::Vector3d> true_ba, true_bg;
};

inline SimImu simulateImu(const SimTrajectory& traj, double rate_hz, double duration_s,
                          const ImuNoise& noise, const Eigen::Vector3d& ba0,
                          const Eigen::Vector3d& bg0, uint32_t seed, bool add_noise = true) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  auto randn = [&]() { return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)); };
  SimImu out;
  const double dt = 1.0 / rate_hz;
  const int64_t dt_ns = static_cast<int64_t>(std::llround(1e9 / rate_hz));
  const int n = static_cast<int>(std::floor(duration_s * rate_hz + 1e-9)) + 1;
  Eigen::Vector3d ba = ba0, bg = bg0;
  for (int k = 0; k < n; ++k) {
    ImuSample s;
    s.t = k * dt_ns;
    const double t = 1e-9 * static_cast<double>(s.t);
    s.acc = traj.accB(t) + ba;
    s.gyro = traj.omegaB(t) + bg;
    if (add_noise) {
      s.acc += noise.acc_noise_density / std::sqrt(dt) * randn();
      s.gyro += noise.gyro_noise_density / std::sqrt(dt) * randn();
    }
    out.samples.push_back(s);
    out.true_ba.push_back(ba);
    out.true_bg.push_back(bg);
    if (add_noise) {
      ba += noise.acc_random_walk * std::sqrt(dt) * randn();
      bg += noise.gyro_random_walk * std::sqrt(dt) * randn();
    }
  }
  return out;
}

}  // namespace superodom::test
