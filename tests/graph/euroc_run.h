// Test helper: the EuRoC V1_01 real-IMU experiment. The ADIS16448 samples of
// euroc_v1_01_micro_kimera feed IMU factors; relative poses between nodes every 0.1 s come from
// the OpenVINS ground truth with added noise (5 mm and 0.1 deg per axis and step, fixed seed).
// The graph starts at the ground-truth pose with zero biases; we compare its biases with the
// ground-truth biases and its causal (newest-node) trajectory's ATE with the chained noisy
// relative poses.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/graph/sliding_window.h"
#include "core/imu/so3.h"

namespace superodom::test {

struct GtRow {
  int64_t t;
  Eigen::Vector3d p, v, bg, ba;
  Eigen::Quaterniond q;
};

inline std::string dataDir() { return std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data"; }

inline std::vector<std::vector<double>> readCsv(const std::string& path,
                                                std::vector<int64_t>* stamps) {
  std::ifstream in(path);
  std::vector<std::vector<double>> rows;
  if (!in) return rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    std::string cell;
    std::getline(ss, cell, ',');
    stamps->push_back(std::stoll(cell));
    std::vector<double> r;
    while (std::getline(ss, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

struct EurocResult {
  size_t nodes = 0;
  double ate_fused = 0, ate_chained = 0;          // RMSE of positions at node times [m]
  double rot_fused = 0, rot_chained = 0;          // RMSE of orientation errors [rad]
  double bg_err = 0, ba_err = 0;                  // |b - b_gt| averaged over the last 10 s
  double bg_err_initial = 0, ba_err_initial = 0;  // |b_gt| at the start (estimate starts at 0)
  double max_solve_ms = 0, mean_solve_ms = 0;
};

inline EurocResult runEuroc(double duration_s, uint32_t seed) {
  EurocResult res;
  std::vector<int64_t> imu_t, gt_t;
  const auto imu_rows = readCsv(dataDir() + "/euroc_v1_01_micro_kimera/mav0/imu0/data.csv", &imu_t);
  const auto gt_rows = readCsv(dataDir() + "/openvins_euroc_groundtruth/V1_01_easy.csv", &gt_t);
  EXPECT_GT(imu_rows.size(), 1000u) << "missing EuRoC IMU data under " << dataDir();
  EXPECT_GT(gt_rows.size(), 100u) << "missing ground truth under " << dataDir();
  if (imu_rows.size() < 1000 || gt_rows.size() < 100) return res;
  std::vector<ImuSample> imu;
  for (size_t i = 0; i < imu_rows.size(); ++i) {
    ImuSample s;
    s.t = imu_t[i];
    s.gyro = Eigen::Vector3d(imu_rows[i][0], imu_rows[i][1], imu_rows[i][2]);
    s.acc = Eigen::Vector3d(imu_rows[i][3], imu_rows[i][4], imu_rows[i][5]);
    imu.push_back(s);
  }
  std::vector<GtRow> gt;
  for (size_t i = 0; i < gt_rows.size(); ++i) {
    const auto& r = gt_rows[i];
    GtRow g;
    g.t = gt_t[i];
    g.p = Eigen::Vector3d(r[0], r[1], r[2]);
    g.q = Eigen::Quaterniond(r[3], r[4], r[5], r[6]).normalized();
    g.v = Eigen::Vector3d(r[7], r[8], r[9]);
    g.bg = Eigen::Vector3d(r[10], r[11], r[12]);
    g.ba = Eigen::Vector3d(r[13], r[14], r[15]);
    gt.push_back(g);
  }
  // Nodes every 0.1 s: every second ground-truth row inside the IMU's time span.
  std::vector<GtRow> nodes;
  for (size_t i = 0; i < gt.size(); i += 2) {
    if (gt[i].t < imu.front().t || gt[i].t > imu.back().t) continue;
    if (gt[i].t - gt.front().t > static_cast<int64_t>(duration_s * 1e9)) break;
    nodes.push_back(gt[i]);
  }
  ImuNoise noise;  // ADIS16448, sensor.yaml of the data set
  noise.gyro_noise_density = 1.6968e-04;
  noise.gyro_random_walk = 1.9393e-05;
  noise.acc_noise_density = 2.0e-3;
  noise.acc_random_walk = 3.0e-3;
  const double sigma_p = 0.005, sigma_th = 0.1 * M_PI / 180.0;
  Eigen::Matrix<double, 6, 6> rel_cov = Eigen::Matrix<double, 6, 6>::Zero();
  rel_cov.diagonal() << Eigen::Vector3d::Constant(sigma_p * sigma_p),
      Eigen::Vector3d::Constant(sigma_th * sigma_th);
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  auto randn3 = [&]() { return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)); };

  WindowOptions wo;
  wo.window_size = 10;
  wo.gravity = 9.81;
  wo.noise = noise;
  SlidingWindowGraph g(wo);
  NavState x0;
  x0.t = nodes[0].t;
  x0.p_W = nodes[0].p;
  x0.q_WB = nodes[0].q;
  x0.v_W = nodes[0].v;
  // Biases start at zero: the data set starts with the rotors spinning, so the static
  // initialiser refuses it (vibration), and convergence from zero is the harder test.
  Matrix15d P0 = Matrix15d::Zero();
  P0.diagonal() << Eigen::Vector3d::Constant(1e-6), Eigen::Vector3d::Constant(1e-6),
      Eigen::Vector3d::Constant(1e-4), Eigen::Vector3d::Constant(0.2 * 0.2),
      Eigen::Vector3d::Constant(0.1 * 0.1);
  g.initialize(x0, P0);
  res.bg_err_initial = nodes[0].bg.norm();
  res.ba_err_initial = nodes[0].ba.norm();
  Eigen::Vector3d p_chain = nodes[0].p;
  Eigen::Quaterniond q_chain = nodes[0].q;
  double re_fused = 0, re_chain = 0;
  double se_fused = 0, se_chain = 0, bg_sum = 0, ba_sum = 0, solve_ms_sum = 0;
  int tail = 0;
  for (size_t k = 1; k < nodes.size(); ++k) {
    const NavState prev = g.newest();
    auto pre = std::make_shared<ImuPreintegration>(
        ImuPreintegration::fromSamples(imu, nodes[k - 1].t, nodes[k].t, prev.b_a, prev.b_g, noise));
    NavState guess = pre->predict(prev, Eigen::Vector3d(0, 0, -wo.gravity));
    guess.t = nodes[k].t;
    g.addNode(guess, pre);
    const Eigen::Vector3d t_meas =
        nodes[k - 1].q.inverse() * (nodes[k].p - nodes[k - 1].p) + sigma_p * randn3();
    const Eigen::Quaterniond q_meas =
        (nodes[k - 1].q.inverse() * nodes[k].q * so3::expQuat(Eigen::Vector3d(sigma_th * randn3())))
            .normalized();
    g.addRelativePose(nodes[k - 1].t, nodes[k].t, t_meas, q_meas, rel_cov, RobustLoss::kNone, 1.0);
    const auto rep = g.solve();
    EXPECT_TRUE(rep.usable);
    solve_ms_sum += rep.time_ms;
    res.max_solve_ms = std::max(res.max_solve_ms, rep.time_ms);
    if (g.size() > wo.window_size) g.marginalizeOldest();
    p_chain += q_chain * t_meas;
    q_chain = (q_chain * q_meas).normalized();
    const NavState x = g.newest();
    se_fused += (x.p_W - nodes[k].p).squaredNorm();
    se_chain += (p_chain - nodes[k].p).squaredNorm();
    re_fused += so3::Log(Eigen::Quaterniond(nodes[k].q.inverse() * x.q_WB)).squaredNorm();
    re_chain += so3::Log(Eigen::Quaterniond(nodes[k].q.inverse() * q_chain)).squaredNorm();
    if (nodes.back().t - nodes[k].t < 10000000000LL) {
      bg_sum += (x.b_g - nodes[k].bg).norm();
      ba_sum += (x.b_a - nodes[k].ba).norm();
      ++tail;
    }
  }
  const double n = static_cast<double>(nodes.size() - 1);
  std::cout << "final b_a " << g.newest().b_a.transpose() << " (gt " << nodes.back().ba.transpose()
            << "), b_g " << g.newest().b_g.transpose() << " (gt " << nodes.back().bg.transpose()
            << ")\n";
  res.nodes = nodes.size();
  res.ate_fused = std::sqrt(se_fused / n);
  res.ate_chained = std::sqrt(se_chain / n);
  res.rot_fused = std::sqrt(re_fused / n);
  res.rot_chained = std::sqrt(re_chain / n);
  res.bg_err = bg_sum / std::max(1, tail);
  res.ba_err = ba_sum / std::max(1, tail);
  res.mean_solve_ms = solve_ms_sum / n;
  std::cout << "EuRoC V1_01 " << duration_s << " s, " << res.nodes << " nodes: ATE fused "
            << res.ate_fused << " m, chained relative poses " << res.ate_chained
            << " m; rotation RMSE fused " << res.rot_fused << " rad, chained " << res.rot_chained
            << " rad; |b_g - gt| " << res.bg_err << " rad/s (start " << res.bg_err_initial
            << "), |b_a - gt| " << res.ba_err << " m/s^2 (start " << res.ba_err_initial
            << "); solve mean " << res.mean_solve_ms << " ms, max " << res.max_solve_ms << " ms\n";
  return res;
}

}  // namespace superodom::test
