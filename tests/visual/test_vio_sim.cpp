// The visual plugin's pipeline on simulated sequences (core/sim, fixed seeds, 320x256 camera to
// keep the test fast):
//  - LiDAR depth: with the VLP-16 sweeps deskewed into the depth map, the monocular window's
//    emitted (visual-only) information observes the translation scale (without depth the scale
//    direction sits at the "no information" ceiling), and where it is observed the emitted
//    (visual-only) translation's error along the motion is consistent with its sigma;
//  - degradation: in dark_room and in front of white_wall the plugin reports FAILED with the
//    reason and emits nothing.
#include <gtest/gtest.h>

#include <superodom/plugin.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "sim_fake_host.h"
#include "visual_odometry.h"

namespace superodom::visual {
namespace {

sim::SimulatedRun simulate(const std::string& scenario, double duration_s, bool lidar) {
  sim::SimulateOptions o;
  o.scenario = scenario;
  o.seed = 1;
  o.duration_s = duration_s;
  o.enable_lidar = lidar;
  o.enable_wheel = o.enable_gnss = false;
  o.camera_width = 320;
  o.camera_height = 256;
  return sim::simulateInMemory(o);
}

struct RunStats {
  size_t factors = 0;
  int depth_priors = 0;
  double median_scale_sigma = 0;  // emitted sigma along the true motion direction [m]
  double translation_error = 0;   // sum over factors of |t_est - t_true| [m]
  // Median over the factors whose sigma along the motion is below 5 cm of |error along the
  // motion| / sigma (a consistent estimate: ~0.67), and how many such factors there are.
  double median_normalised_error = 0;
  size_t observed_scale_factors = 0;
  double path = 0;  // sum of |t_true| [m]
};

RunStats runVio(const sim::SimulatedRun& run, bool feed_lidar) {
  test::SimFakeHost fh(run);
  Host host(&fh.api);
  // The window's marginal covariance (without the track-sharing factor, see
  // BackEndParams::share_track_information): what the images and the depth observe.
  VisualOdometryParams params = parseVisualParams(test::simVisualParams(run.info, feed_lidar));
  params.back_end.share_track_information = false;
  VisualOdometry vo(host, params);
  test::replaySim(vo, run, feed_lidar);
  EXPECT_EQ(fh.rejections, 0);
  RunStats s;
  s.factors = fh.factors.size();
  s.depth_priors = vo.counters().depth_priors;
  std::vector<double> sig, norm_err;
  for (const auto& f : fh.factors) {
    const Eigen::Isometry3d G = fh.truthPose(f.t0).inverse() * fh.truthPose(f.t1);
    const Eigen::Vector3d t_est(f.translation[0], f.translation[1], f.translation[2]);
    s.translation_error += (t_est - G.translation()).norm();
    s.path += G.translation().norm();
    if (G.translation().norm() < 0.02) continue;  // at rest the direction is undefined
    const Eigen::Vector3d u = G.translation().normalized();
    Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f.covariance);
    sig.push_back(std::sqrt(u.dot(C.topLeftCorner<3, 3>() * u)));
    if (sig.back() < 0.05)
      norm_err.push_back(std::abs((t_est - G.translation()).dot(u)) / sig.back());
  }
  if (!sig.empty()) {
    std::nth_element(sig.begin(), sig.begin() + sig.size() / 2, sig.end());
    s.median_scale_sigma = sig[sig.size() / 2];
  }
  s.observed_scale_factors = norm_err.size();
  if (!norm_err.empty()) {
    std::nth_element(norm_err.begin(), norm_err.begin() + norm_err.size() / 2, norm_err.end());
    s.median_normalised_error = norm_err[norm_err.size() / 2];
  }
  return s;
}

TEST(VioSim, LidarDepthFixesScale) {
  const auto run = simulate("courtyard", 6.0, true);
  const RunStats mono = runVio(run, false);
  const RunStats depth = runVio(run, true);
  std::printf(
      "courtyard 6 s, 320x256 mono: %zu / %zu factors; sigma along the motion %.4f m (mono) vs "
      "%.4f m (LiDAR depth, %d feature depths); summed relative translation error %.4f m vs "
      "%.4f m over %.2f m; with depth %zu factors observe the scale (sigma < 5 cm), median "
      "|error| / sigma along the motion %.2f\n",
      mono.factors, depth.factors, mono.median_scale_sigma, depth.median_scale_sigma,
      depth.depth_priors, mono.translation_error, depth.translation_error, depth.path,
      depth.observed_scale_factors, depth.median_normalised_error);
  ASSERT_GE(mono.factors, 20u);
  ASSERT_GE(depth.factors, 20u);
  EXPECT_EQ(mono.depth_priors, 0);
  EXPECT_GT(depth.depth_priors, 150);  // 181 (216 before grazing planes were excluded)
  // Monocular images alone do not observe the scale: the emitted sigma along the motion is at
  // the ceiling (max_output_sigma_translation); with LiDAR depth it is observed.
  EXPECT_GT(mono.median_scale_sigma, 0.5);
  EXPECT_LT(depth.median_scale_sigma, 0.05);
  // The emitted translation is the images' own (visual-only) estimate: where the depth observes
  // the scale its error along the motion is consistent with the emitted sigma (a median of
  // |N(0,1)| is 0.67). Without depth the scale direction keeps the window's (IMU) value, which
  // the ceiling sigma tells the core not to trust, so the summed errors are not comparable.
  EXPECT_GE(depth.observed_scale_factors, 6u);
  EXPECT_GT(depth.median_normalised_error, 0.2);
  EXPECT_LT(depth.median_normalised_error, 2.0);
}

TEST(VioSim, FailsInDarkRoomAndInFrontOfWhiteWall) {
  struct Case {
    const char* scenario;
    std::vector<std::string> reasons;  // accepted reason prefixes
  };
  for (const Case& c :
       {Case{"dark_room", {"too dark"}}, Case{"white_wall", {"textureless", "too few features"}}}) {
    SCOPED_TRACE(c.scenario);
    const auto run = simulate(c.scenario, 3.0, false);
    test::SimFakeHost fh(run);
    Host host(&fh.api);
    VisualOdometry vo(host, parseVisualParams(test::simVisualParams(run.info, false)));
    for (const auto& m : run.measurements) test::feedSimMeasurement(vo, m, 0, false);
    EXPECT_EQ(fh.factors.size(), 0u);
    EXPECT_EQ(vo.health(), SOD_HEALTH_FAILED);
    ASSERT_FALSE(fh.health.empty());
    const std::string& reason = fh.health.back().reason;
    bool known = false;
    for (const auto& r : c.reasons) known = known || reason.rfind(r, 0) == 0;
    EXPECT_TRUE(known) << reason;
    std::printf("%s: health FAILED, \"%s\" (%d frames, %d failed)\n", c.scenario, reason.c_str(),
                vo.counters().frames, vo.counters().failed_frames);
  }
}

}  // namespace
}  // namespace superodom::visual
