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

#include <cstring>
#include <memory>
#include <vector>

#include "sim_fake_host.h"
#include "visual_odometry.h"

namespace superodom::visual {
namespace {

struct Replay {
  std::vector<sod_factor> factors;
  std::vector<test::SimHealth> health;
  int keyframes = 0, depth_priors = 0;
};

Replay replay(const sim::SimulatedRun& run) {
  test::SimFakeHost fh(run);
  Host host(&fh.api);
  VisualOdometry vo(host, parseVisualParams(test::simVisualParams(run.info, true)));
  const sod_time_ns cam_offset = std::llround(run.info.rig.camera.time_offset_s * 1e9);
  for (const auto& m : run.measurements) test::feedSimMeasurement(vo, m, cam_offset, true);
  return {fh.factors, fh.health, vo.counters().keyframes, vo.counters().depth_priors};
}

// Byte comparison of the factor's payload (the fields the plugin writes; not padding).
bool sameBits(const sod_factor& a, const sod_factor& b) {
  return a.kind == b.kind && a.t0 == b.t0 && a.t1 == b.t1 &&
         std::memcmp(a.translation, b.translation, sizeof(a.translation)) == 0 &&
         std::memcmp(a.rotation, b.rotation, sizeof(a.rotation)) == 0 &&
         std::memcmp(a.covariance, b.covariance, sizeof(a.covariance)) == 0;
}

TEST(VioRepeatability, SimFullReplayGivesIdenticalFactors) {
  sim::SimulateOptions o;
  o.scenario = "courtyard";
  o.seed = 1;
  o.duration_s = 6.0;  // 2 s rest, then the walk: the window fills and marginalises
  o.enable_wheel = o.enable_gnss = false;
  o.camera_width = 320;
  o.camera_height = 256;
  const sim::SimulatedRun run = sim::simulateInMemory(o);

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

}  // namespace
}  // namespace superodom::visual
