// Real IMU over the full 145 s of EuRoC V1_01 (about 3 s of run time, so not labelled long).
#include "tests/graph/euroc_run.h"

namespace superodom {
namespace {

TEST(EurocV101, Full145sBiasesConvergeAndFusionBeatsOdometry) {
  const auto r = test::runEuroc(1000.0, 2024);
  ASSERT_GT(r.nodes, 1400u);
  // Mean |b - b_gt| over the last 10 s, from zero initial biases (|b_gt| = 0.080 rad/s and
  // 0.075 m/s^2 at the start).
  EXPECT_LT(r.bg_err, 0.002);  // [rad/s]
  EXPECT_LT(r.ba_err, 0.06);   // [m/s^2]
  // The IMU removes the rotation drift of chained odometry, which halves the position error.
  EXPECT_LT(r.rot_fused, r.rot_chained);
  EXPECT_LT(r.ate_fused, r.ate_chained);
}

}  // namespace
}  // namespace superodom
