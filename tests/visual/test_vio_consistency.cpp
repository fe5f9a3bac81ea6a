// Consistency of the visual plugin's RELATIVE_POSE factors against the ground truth on a
// simulated courtyard walk with LiDAR depth (core/sim in memory, fixed seed): per factor the
// error e = [t_est - t_true; Log(R_true^T R_est)] over the ABI's [dp_B0, dtheta] tangent, its
// NEES e^T Sigma^-1 e, and the error along the true motion relative to the travelled distance
// (the scale error). A factor whose covariance is honest has a mean NEES near its observed
// degrees of freedom. The fake host preintegrates with the true biases and predicts the truth
// plus a smooth error (tests/visual/sim_fake_host.h).
#include <gtest/gtest.h>

#include <superodom/plugin.hpp>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "sim_fake_host.h"
#include "visual_odometry.h"

namespace superodom::visual {
namespace {

struct FactorError {
  double t = 0;      // factor end [s of trajectory time]
  double nees = 0;   // 6-dof
  double scale = 0;  // error along the true motion / |t_true|
  double sigma = 0;  // emitted sigma along the true motion [m]
  double error = 0;  // along the true motion [m]
  double reuse = 1;  // the factor's BackEndParams::share_track_information multiplier
};

struct Consistency {
  size_t factors = 0;
  double mean_nees = 0;  // against the window's marginal (the emitted covariance / reuse)
  double mean_reuse = 0;
  double rms_scale = 0;
};

Consistency summarise(const std::vector<FactorError>& fs) {
  Consistency c;
  c.factors = fs.size();
  if (fs.empty()) return c;
  for (const auto& f : fs) {
    c.mean_nees += f.nees * f.reuse;
    c.mean_reuse += f.reuse;
    c.rms_scale += f.scale * f.scale;
  }
  const double n = static_cast<double>(fs.size());
  c.mean_nees /= n;
  c.mean_reuse /= n;
  c.rms_scale = std::sqrt(c.rms_scale / n);
  return c;
}

// t_min: factors ending before this trajectory time are left out (the walk starts after a 2 s
// rest, and the first keyframes after it have no parallax yet).
std::vector<FactorError> runCourtyard(double duration_s, int width, int height,
                                      bool visual_only_estimate, double t_min) {
  sim::SimulateOptions o;
  o.scenario = "courtyard";
  o.seed = 1;
  o.duration_s = duration_s;
  o.enable_wheel = o.enable_gnss = false;
  o.camera_width = width;
  o.camera_height = height;
  const sim::SimulatedRun run = sim::simulateInMemory(o);
  test::SimFakeHost fh(run);
  Host host(&fh.api);
  VisualOdometryParams params = parseVisualParams(test::simVisualParams(run.info, true));
  params.back_end.visual_only_estimate = visual_only_estimate;
  // The window's factors at the keyframes' image times (the move onto the LiDAR stamps is
  // tested in test_vio_repeatability), one factor per keyframe so `reuse` lines up.
  params.keyframes.align_to_lidar = false;
  VisualOdometry vo(host, params);
  const sod_time_ns cam_offset = test::simCameraOffsetNs(run);
  std::vector<double> reuse;  // per emitted factor
  for (const auto& m : run.measurements) {
    if (test::feedSimMeasurement(vo, m, cam_offset, true) && fh.factors.size() > reuse.size())
      reuse.push_back(vo.counters().last_information_reuse);
  }
  std::vector<FactorError> out;
  const bool verbose = std::getenv("SUPERODOM_TEST_VERBOSE") != nullptr;
  for (size_t i = 0; i < fh.factors.size(); ++i) {
    const sod_factor& f = fh.factors[i];
    const Eigen::Isometry3d G = fh.truthPose(f.t0).inverse() * fh.truthPose(f.t1);
    const Eigen::Vector3d t_est(f.translation[0], f.translation[1], f.translation[2]);
    const Eigen::Quaterniond q_est(f.rotation[3], f.rotation[0], f.rotation[1], f.rotation[2]);
    Eigen::Matrix<double, 6, 1> e;
    const Eigen::AngleAxisd dR(Eigen::Quaterniond(G.linear()).conjugate() * q_est);
    e << t_est - G.translation(), dR.angle() * dR.axis();
    Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f.covariance);
    FactorError fe;
    fe.t = (f.t1 - run.info.t0_ns) * 1e-9;
    if (fe.t < t_min) continue;
    fe.nees = e.dot(C.ldlt().solve(e));
    fe.reuse = reuse[i];
    const double d = G.translation().norm();
    if (d < 0.05) continue;  // at rest the scale error is undefined
    const Eigen::Vector3d u = G.translation() / d;
    fe.scale = e.head<3>().dot(u) / d;
    fe.sigma = std::sqrt(u.dot(C.topLeftCorner<3, 3>() * u));
    fe.error = e.head<3>().dot(u);
    if (verbose)
      std::printf("t=%.2f reuse=%.2f nees=%.2f scale=%+.2f%% sigma_along=%.4f m error %+.4f m\n",
                  fe.t, fe.reuse, fe.nees, 100 * fe.scale, fe.sigma, fe.error);
    out.push_back(fe);
  }
  return out;
}

// The emitted relative pose is the visual(+LiDAR depth)-only estimate, consistent with the
// window's visual-only marginal covariance: mean NEES against it (the emitted covariance divided
// by the track-sharing factor) within [1, 8], about the 6 observed degrees of freedom. The
// window's fused estimate (visual_only_estimate false) scores ~0.3: its accuracy is the IMU's,
// which the core integrates itself, so emitting it with the images' covariance hands the core
// its own IMU information a second time. The sharing factor lies between 2 and window_size - 1
// in a walk with long tracks. In the core (configs/sim_vio.json, sim_full.json) the fused
// estimate made the courtyard 0.51 / 0.0070 m ATE (plugins/visual/README.md).
TEST(VioConsistency, CourtyardWithLidarDepth) {
  const Consistency v = summarise(runCourtyard(8.0, 320, 256, true, 4.0));
  const Consistency fused = summarise(runCourtyard(8.0, 320, 256, false, 4.0));
  std::printf(
      "courtyard 8 s, 320x256, LiDAR depth, factors after 4 s: visual-only estimate %zu "
      "factors, mean NEES %.2f (emitted covariance / mean sharing factor %.2f), scale "
      "error rms %.2f%%; window's fused estimate: mean NEES %.2f, scale error rms %.2f%%\n",
      v.factors, v.mean_nees, v.mean_reuse, 100 * v.rms_scale, fused.mean_nees,
      100 * fused.rms_scale);
  ASSERT_GE(v.factors, 12u);
  EXPECT_GT(v.mean_nees, 1.0);  // not pessimistic (the images' information would be wasted)
  EXPECT_LT(v.mean_nees, 8.0);  // not overconfident
  EXPECT_GT(v.mean_reuse, 2.0);
  EXPECT_LT(v.mean_reuse, 7.0);  // window_size 8
  // The fused estimate is far more accurate than the visual covariance says: the IMU's share.
  EXPECT_LT(fused.mean_nees, 1.0);
}

}  // namespace
}  // namespace superodom::visual
