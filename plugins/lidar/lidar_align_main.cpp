// superodom-lidar-align: registers SOURCE onto TARGET (PLY or PCD) with the LiDAR odometry's own
// steps (downsampling, PCA features, dynamic octree map, multi-metric ICP) and prints
// T_target_source, its 6x6 covariance over [dp_target, dtheta_source] and the degeneracy summary.
//
//   superodom-lidar-align SOURCE TARGET [--init "x y z roll pitch yaw" | --init-file 4x4.txt]
//                         [--voxel V] [--prior-sigma "sigma_t sigma_r"]
//
// Exit code 0 on success, 1 with one message on bad input or a failed registration.
#include "cloud_registration.h"
#include "point_cloud_io.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

namespace sl = superodom::lidar;

namespace {

sl::Pose parseInit(const std::string& text) {
  std::istringstream in(text);
  double v[6];
  for (double& x : v)
    if (!(in >> x))
      throw std::runtime_error(
          "--init: expected 6 numbers \"x y z roll pitch yaw\" "
          "[m, rad], got \"" +
          text + "\"");
  std::string extra;
  if (in >> extra) throw std::runtime_error("--init: more than 6 numbers in \"" + text + "\"");
  return sl::Pose::fromXyzRpy(v[0], v[1], v[2], v[3], v[4], v[5]);
}

sl::Pose readInitFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("--init-file: cannot open '" + path + "'");
  Eigen::Matrix4d M;
  for (int i = 0; i < 16; ++i)
    if (!(in >> M(i / 4, i % 4)))
      throw std::runtime_error("--init-file: '" + path +
                               "' does not hold 16 numbers (a 4x4 matrix)");
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-3 || !M.allFinite())
    throw std::runtime_error("--init-file: '" + path + "' is not a rigid transform");
  return sl::Pose::fromMatrix(M);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Register a source point cloud onto a target (PLY or PCD) with superodom's "
      "multi-metric ICP; prints T_target_source, its covariance and degeneracy."};
  std::string source, target, init, init_file, prior_sigma;
  double voxel = 0.25;
  app.add_option("SOURCE", source, "source cloud (.ply or .pcd)")->required();
  app.add_option("TARGET", target, "target cloud (.ply or .pcd)")->required();
  auto* o_init =
      app.add_option("--init", init, "initial T_target_source \"x y z roll pitch yaw\" [m, rad]");
  auto* o_file =
      app.add_option("--init-file", init_file, "initial T_target_source as a 4x4 text matrix");
  o_init->excludes(o_file);
  app.add_option("--voxel", voxel, "source downsampling voxel [m]")->check(CLI::PositiveNumber);
  app.add_option(
      "--prior-sigma", prior_sigma,
      "use the initial pose as a prior with these std devs \"sigma_t sigma_r\" [m, rad]");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 1;
  }
  try {
    sl::Pose T0;
    if (!init.empty()) T0 = parseInit(init);
    if (!init_file.empty()) T0 = readInitFile(init_file);
    const auto src = sl::loadPointCloud(source);
    const auto tgt = sl::loadPointCloud(target);
    sl::RegistrationParams params;
    params.source_voxel_size = voxel;
    sl::PosePrior prior;
    const sl::PosePrior* prior_ptr = nullptr;
    if (!prior_sigma.empty()) {
      std::istringstream in(prior_sigma);
      double st = 0, sr = 0;
      if (!(in >> st >> sr) || !(st > 0) || !(sr > 0))
        throw std::runtime_error(
            "--prior-sigma: expected two positive numbers \"sigma_t sigma_r\"");
      prior.T = T0;
      prior.covariance.setZero();
      prior.covariance.diagonal() << st * st, st * st, st * st, sr * sr, sr * sr, sr * sr;
      prior_ptr = &prior;
    }
    const sl::RegistrationResult r = sl::registerClouds(src, tgt, T0, prior_ptr, params);
    if (!r.icp.valid)
      throw std::runtime_error(
          "registration failed: too few correspondences (is the initial "
          "guess within ~1 m of the answer?)");
    Eigen::IOFormat fmt(9, 0, " ", "\n", "", "", "", "");
    std::cout << "# T_target_source (4x4)\n" << r.icp.T.matrix().format(fmt) << "\n";
    std::cout << "# covariance 6x6 over [dp_target (m), dtheta_source (rad)]\n"
              << r.covariance.format(fmt) << "\n";
    std::cout << "# converged: " << (r.icp.converged ? "yes" : "no") << " after "
              << r.icp.iterations
              << " iterations; correspondences point/line/plane: " << r.icp.num_correspondences[0]
              << "/" << r.icp.num_correspondences[1] << "/" << r.icp.num_correspondences[2]
              << "; rmse " << r.icp.rmse << " m\n";
    std::cout << "# degenerate directions: " << r.degeneracy.summary() << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "superodom-lidar-align: " << e.what() << "\n";
    return 1;
  }
}
