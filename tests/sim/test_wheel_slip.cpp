// The simulator's opt-in wheel slip stretch (`--wheel-slip START:END[:FACTOR[:YAW_RATE]]`): the
// wheels report motion the body did not do, while the IMU, the ground truth and every noise
// stream stay exactly what the same seed gives without the option.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include "core/sim/simulator.h"

namespace {

using namespace superodom::sim;

SimulateOptions wheelRun(double duration_s) {
  SimulateOptions o;
  o.scenario = "courtyard";
  o.seed = 3;
  o.duration_s = duration_s;
  o.enable_lidar = o.enable_camera = o.enable_gnss = false;
  return o;
}

TEST(WheelSlipSpec, ParsesDefaultsAndAllFields) {
  SlipInterval s = parseWheelSlip("6:9");
  EXPECT_DOUBLE_EQ(s.t0, 6.0);
  EXPECT_DOUBLE_EQ(s.t1, 9.0);
  EXPECT_DOUBLE_EQ(s.gain, 1.5);  // default FACTOR 2.5 = 1 + gain
  EXPECT_DOUBLE_EQ(s.yaw_rate, 0.0);
  s = parseWheelSlip("1.5:2.25:3:-0.2");
  EXPECT_DOUBLE_EQ(s.t0, 1.5);
  EXPECT_DOUBLE_EQ(s.t1, 2.25);
  EXPECT_DOUBLE_EQ(s.gain, 2.0);
  EXPECT_DOUBLE_EQ(s.yaw_rate, -0.2);
  // FACTOR 1 with a yaw rate: a pure skid.
  EXPECT_DOUBLE_EQ(parseWheelSlip("3:4:1:0.5").gain, 0.0);
}

TEST(WheelSlipSpec, RejectsBadValuesWithTheValueInTheMessage) {
  for (const char* bad : {"", "6", "6:", ":9", "6:9:", "a:9", "6:9x", "9:6", "6:6", "-1:2", "6:9:0",
                          "6:9:-2", "6:9:2:nan", "6:9:2:0.1:5", "6:inf"}) {
    try {
      parseWheelSlip(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(std::string("'") + bad + "'"), std::string::npos)
          << e.what();
    }
  }
}

TEST(WheelSlipSpec, SeveralStretchesAreSortedAndMustNotOverlap) {
  const auto v = parseWheelSlips({"10:12", "3:4:2"});
  ASSERT_EQ(v.size(), 2u);
  EXPECT_DOUBLE_EQ(v[0].t0, 3.0);
  EXPECT_DOUBLE_EQ(v[1].t0, 10.0);
  EXPECT_TRUE(parseWheelSlips({"none"}).empty());
  EXPECT_THROW(parseWheelSlips({"3:5", "4:6"}), std::invalid_argument);
  EXPECT_THROW(parseWheelSlips({"none", "4:6"}), std::invalid_argument);
}

TEST(WheelSlipSpec, StretchBeyondTheRunIsRejected) {
  SimulateOptions o = wheelRun(10.0);
  o.wheel_slips = parseWheelSlips({"8:12"});
  EXPECT_THROW(prepareSimulation(o), std::invalid_argument);
  std::ostringstream log, err;
  o.out_bag = "/nonexistent/never.bag";
  EXPECT_EQ(runSimulate(o, log, err), 2);
  EXPECT_NE(err.str().find("wheel slip"), std::string::npos) << err.str();
}

TEST(WheelSlip, OnlyTheWheelsInsideTheStretchChange) {
  const double kT0 = 6.0, kT1 = 9.0, kFactor = 2.5, kYawRate = 0.15;
  SimulateOptions clean = wheelRun(12.0);
  clean.wheel_slips = std::vector<SlipInterval>{};  // no slip at all
  SimulateOptions slip = clean;
  slip.wheel_slips = std::vector<SlipInterval>{{kT0, kT1, kFactor - 1.0, kYawRate}};
  const SimulatedRun a = simulateInMemory(clean);
  const SimulatedRun b = simulateInMemory(slip);
  ASSERT_TRUE(a.info.wheel_slips.empty());
  ASSERT_EQ(b.info.wheel_slips.size(), 1u);
  EXPECT_DOUBLE_EQ(b.info.wheel_slips[0].yaw_rate, kYawRate);

  // Ground truth and the IMU: identical (the body does not feel the wheels spin).
  ASSERT_EQ(a.ground_truth.size(), b.ground_truth.size());
  for (size_t i = 0; i < a.ground_truth.size(); ++i) {
    ASSERT_EQ(a.ground_truth[i].p_W, b.ground_truth[i].p_W) << i;
    ASSERT_EQ(a.ground_truth[i].q_W_B.coeffs(), b.ground_truth[i].q_W_B.coeffs()) << i;
  }
  ASSERT_EQ(a.measurements.size(), b.measurements.size());
  const double offset = a.info.rig.wheel.time_offset_s;
  int inside = 0, outside = 0, imu = 0;
  for (size_t i = 0; i < a.measurements.size(); ++i) {
    const auto& ma = a.measurements[i];
    const auto& mb = b.measurements[i];
    ASSERT_EQ(ma.sensor, mb.sensor);
    ASSERT_EQ(ma.t, mb.t);
    if (ma.sensor == "imu") {
      ASSERT_EQ(ma.imu.acc[0], mb.imu.acc[0]);
      ASSERT_EQ(ma.imu.gyro[2], mb.imu.gyro[2]);
      ++imu;
      continue;
    }
    ASSERT_EQ(ma.sensor, "wheel");
    const double t = (ma.t - kRunStartNs) * 1e-9 + offset;  // trajectory time
    if (t >= kT0 && t < kT1) {
      // Same noise draw: the slip run's speed is the clean one scaled, its yaw rate shifted.
      // (measured = (1 + scale) (1 + gain) v + n, so slip - factor * clean = (1 - factor) n.)
      EXPECT_NEAR(mb.wheel.linear[0] - kFactor * ma.wheel.linear[0], 0.0, 0.12) << t;
      EXPECT_NEAR(mb.wheel.angular[2] - ma.wheel.angular[2], kYawRate, 1e-12) << t;
      ++inside;
    } else {
      ASSERT_EQ(ma.wheel.linear[0], mb.wheel.linear[0]) << t;
      ASSERT_EQ(ma.wheel.angular[2], mb.wheel.angular[2]) << t;
      ++outside;
    }
  }
  EXPECT_NEAR(inside, 3.0 * 50.0, 2.0);  // 3 s at 50 Hz
  EXPECT_GT(outside, 400);
  EXPECT_GT(imu, 4700);
}

TEST(WheelSlip, OverrideKeepsEveryOtherSensorOfTheSeed) {
  // With all sensors but the camera (cheap enough), only wheel messages may differ.
  SimulateOptions drawn = wheelRun(4.0);
  drawn.enable_lidar = drawn.enable_gnss = true;
  SimulateOptions given = drawn;
  given.wheel_slips = std::vector<SlipInterval>{{2.5, 3.0, 2.0}};
  const SimulatedRun a = simulateInMemory(drawn);
  const SimulatedRun b = simulateInMemory(given);
  ASSERT_EQ(a.measurements.size(), b.measurements.size());
  int lidar = 0, gnss = 0;
  for (size_t i = 0; i < a.measurements.size(); ++i) {
    const auto& ma = a.measurements[i];
    const auto& mb = b.measurements[i];
    ASSERT_EQ(ma.sensor, mb.sensor);
    ASSERT_EQ(ma.t, mb.t);
    if (ma.sensor == "lidar") {
      ASSERT_EQ(ma.cloud.xyz, mb.cloud.xyz);
      ++lidar;
    } else if (ma.sensor == "gnss") {
      ASSERT_EQ(ma.gnss.status, mb.gnss.status);
      ASSERT_EQ(std::memcmp(&ma.gnss.latitude_deg, &mb.gnss.latitude_deg, sizeof(double)), 0);
      ++gnss;
    }
  }
  EXPECT_GT(lidar, 30);
  EXPECT_GT(gnss, 15);
}

}  // namespace
