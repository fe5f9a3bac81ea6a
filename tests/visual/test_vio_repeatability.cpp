// Bit-for-bit repeatability of the visual plugin: a short sim_full-like replay (simulated
// courtyard, mono camera with the LiDAR sweeps routed to the plugin for feature depth, core/sim
// in memory, fixed seed) run three times in one process gives identical factors, byte for byte.
// Between the runs the heap is perturbed (blocks of assorted sizes held), so every run's
// landmarks, keyframes and Ceres blocks sit at other addresses: anything that orders the
// computation by address (a std::set of pointers feeding the Schur complement's column order,
// as the marginalisation once did) changes the last bits and fails here. `superodom run` in
// replay mode must give the same trajectory on every run; addresses differ between processes
// through ASLR, which is what made configs/sim_full.json drift between runs.
#include <gtest/gtest.h>

#include <superodom/plugin.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "sim_fake_host.h"
#include "visual_odometry.h"

namespace superodom::visual {
namespace {

// Courtyard, 6 s (2 s rest, then the walk: the window fills and marginalises), 320x256 mono
// camera and the VLP-16, simulated once for both tests.
const sim::SimulatedRun& courtyardRun() {
  static const sim::SimulatedRun run = [] {
    sim::SimulateOptions o;
    o.scenario = "courtyard";
    o.seed = 1;
    o.duration_s = 6.0;
    o.enable_wheel = o.enable_gnss = false;
    o.camera_width = 320;
    o.camera_height = 256;
    return sim::simulateInMemory(o);
  }();
  return run;
}

struct Replay {
  std::vector<sod_factor> factors;
  std::vector<test::SimHealth> health;
  int keyframes = 0, depth_priors = 0;
};

Replay replay(const sim::SimulatedRun& run, bool align_to_lidar = true, bool lidar_depth = true,
              bool align_only_shared_input = false) {
  test::SimFakeHost fh(run);
  Host host(&fh.api);
  VisualOdometryParams params = parseVisualParams(test::simVisualParams(run.info, true));
  params.keyframes.align_to_lidar = align_to_lidar;
  params.keyframes.align_only_shared_input = align_only_shared_input;
  params.lidar_depth.enabled = lidar_depth;
  VisualOdometry vo(host, params);
  test::replaySim(vo, run, true);
  return {fh.factors, fh.health, vo.counters().keyframes, vo.counters().depth_priors};
}

bool marked(const sod_factor& f) { return (f.flags & SOD_FACTOR_FLAG_SHARED_INPUT) != 0; }

// Byte comparison of the factor's payload (the fields the plugin writes; not padding).
bool sameBits(const sod_factor& a, const sod_factor& b) {
  return a.kind == b.kind && a.t0 == b.t0 && a.t1 == b.t1 &&
         std::memcmp(a.translation, b.translation, sizeof(a.translation)) == 0 &&
         std::memcmp(a.rotation, b.rotation, sizeof(a.rotation)) == 0 &&
         std::memcmp(a.covariance, b.covariance, sizeof(a.covariance)) == 0;
}

TEST(VioRepeatability, SimFullReplayGivesIdenticalFactors) {
  const sim::SimulatedRun& run = courtyardRun();

  const Replay first = replay(run);
  ASSERT_GT(first.keyframes, 12);  // more than window_size: marginalisation happened
  ASSERT_GE(first.factors.size(), 10u);
  ASSERT_GT(first.depth_priors, 0);  // the LiDAR-depth path ran

  for (int pass = 1; pass <= 2; ++pass) {
    // Shift the allocator's state: hold blocks of assorted sizes during the next replay.
    std::vector<std::unique_ptr<char[]>> hold;
    for (int i = 0; i < 200 * pass; ++i) hold.emplace_back(new char[16 + (i * 37) % 400]);
    const Replay again = replay(run);
    ASSERT_EQ(again.keyframes, first.keyframes) << "pass " << pass;
    ASSERT_EQ(again.factors.size(), first.factors.size()) << "pass " << pass;
    for (size_t i = 0; i < first.factors.size(); ++i)
      EXPECT_TRUE(sameBits(first.factors[i], again.factors[i]))
          << "pass " << pass << ": factor " << i << " of " << first.factors.size()
          << " differs (t1 = " << first.factors[i].t1 << " ns)";
    ASSERT_EQ(again.health.size(), first.health.size());
    for (size_t i = 0; i < first.health.size(); ++i) {
      EXPECT_EQ(again.health[i].state, first.health[i].state);
      EXPECT_EQ(again.health[i].reason, first.health[i].reason);
    }
  }
}

// Mean translation error [m] of the factors against the truth at their own ends.
double meanTranslationError(const std::vector<sod_factor>& fs, const test::SimFakeHost& fh) {
  double sum = 0;
  for (const auto& f : fs) {
    const Eigen::Isometry3d G = fh.truthPose(f.t0).inverse() * fh.truthPose(f.t1);
    sum += (Eigen::Vector3d(f.translation[0], f.translation[1], f.translation[2]) - G.translation())
               .norm();
  }
  return fs.empty() ? 0.0 : sum / static_cast<double>(fs.size());
}

// With the LiDAR routed to the plugin, every factor ends on sweep stamps (the LiDAR odometry's
// node times), none spans zero time, and moving the ends with the IMU prediction (the fake
// host's prediction error is smooth, 5 cm / 0.5 deg over seconds) costs no accuracy: the mean
// translation error stays within 10 % + 1 mm of the factors at the image times.
TEST(VioRepeatability, FactorsMoveOntoLidarStamps) {
  const sim::SimulatedRun& run = courtyardRun();
  std::vector<sod_time_ns> stamps;
  for (const auto& m : run.measurements)
    if (m.kind == SOD_MEAS_POINT_CLOUD) stamps.push_back(m.t);
  ASSERT_GT(stamps.size(), 40u);
  const Replay aligned = replay(run, true), at_images = replay(run, false);
  ASSERT_GE(aligned.factors.size(), 10u);
  ASSERT_GE(at_images.factors.size(), aligned.factors.size());
  for (const auto& f : aligned.factors) {
    EXPECT_TRUE(std::binary_search(stamps.begin(), stamps.end(), f.t0)) << f.t0;
    EXPECT_TRUE(std::binary_search(stamps.begin(), stamps.end(), f.t1)) << f.t1;
    EXPECT_LT(f.t0, f.t1);
  }
  for (size_t i = 1; i < aligned.factors.size(); ++i)
    EXPECT_LE(aligned.factors[i - 1].t1, aligned.factors[i].t0);  // a chain, in time order
  test::SimFakeHost fh(run);
  const double e_aligned = meanTranslationError(aligned.factors, fh);
  const double e_images = meanTranslationError(at_images.factors, fh);
  std::printf(
      "mean translation error: %.4f m on LiDAR stamps (%zu factors), %.4f m at image "
      "times (%zu)\n",
      e_aligned, aligned.factors.size(), e_images, at_images.factors.size());
  EXPECT_LT(e_aligned, 1.1 * e_images + 1e-3);
}

// A factor whose window held a LiDAR depth prior is marked SOD_FACTOR_FLAG_SHARED_INPUT (its
// scale comes from the sweeps the LiDAR plugin also registers); without depth none is.
TEST(VioRepeatability, DepthCarryingFactorsAreMarkedSharedInput) {
  const sim::SimulatedRun& run = courtyardRun();
  auto count = [](const Replay& r) {
    size_t n = 0;
    for (const auto& f : r.factors) n += marked(f) ? 1 : 0;
    return n;
  };
  const Replay with = replay(run);
  ASSERT_GT(with.depth_priors, 0);
  EXPECT_GT(count(with), with.factors.size() / 2);
  const Replay without = replay(run, true, false);
  ASSERT_GE(without.factors.size(), 10u);
  EXPECT_EQ(count(without), 0u);
}

// keyframes.align_only_shared_input (the default): the marked factors move onto the sweep stamps
// as with every factor moved, the unmarked ones keep their image times (the same values as with
// align_to_lidar off), and the whole sequence stays in time order.
TEST(VioRepeatability, OnlySharedInputFactorsMoveOntoLidarStamps) {
  const sim::SimulatedRun& run = courtyardRun();
  std::vector<sod_time_ns> stamps;
  for (const auto& m : run.measurements)
    if (m.kind == SOD_MEAS_POINT_CLOUD) stamps.push_back(m.t);
  const Replay only = replay(run, true, true, true), all = replay(run, true, true, false),
               none = replay(run, false, true, false);
  size_t n_marked = 0, n_unmarked = 0;
  for (const auto& f : only.factors) {
    const bool on_stamps = std::binary_search(stamps.begin(), stamps.end(), f.t0) &&
                           std::binary_search(stamps.begin(), stamps.end(), f.t1);
    if (marked(f)) {
      ++n_marked;
      EXPECT_TRUE(on_stamps) << f.t0 << " " << f.t1;
      // The same factor as when every factor is moved.
      const auto it = std::find_if(all.factors.begin(), all.factors.end(),
                                   [&](const sod_factor& g) { return g.t1 == f.t1; });
      EXPECT_TRUE(it != all.factors.end() && sameBits(*it, f)) << f.t1;
    } else {
      ++n_unmarked;
      const auto it = std::find_if(none.factors.begin(), none.factors.end(),
                                   [&](const sod_factor& g) { return g.t1 == f.t1; });
      EXPECT_TRUE(it != none.factors.end() && sameBits(*it, f)) << f.t1;
    }
  }
  EXPECT_GT(n_marked, only.factors.size() / 2);
  EXPECT_GT(n_unmarked, 0u);  // the first factors, before the first depth prior
  for (size_t i = 1; i < only.factors.size(); ++i)
    EXPECT_LE(only.factors[i - 1].t1, only.factors[i].t1);
}

}  // namespace
}  // namespace superodom::visual
