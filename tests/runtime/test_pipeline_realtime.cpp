// The real-time pipeline's threads (docs/architecture.md, "Execution modes"): the core thread
// solves the window while the pushing thread goes on integrating IMU samples and emitting their
// states, and the core then catches up on every sample it has not stepped yet. A solve is held
// open through Estimator::setSolveHook, so the test does not depend on how long a solve takes.
#include "core/config/deployment.h"
#include "core/io/measurement.h"
#include "core/runtime/pipeline.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <random>
#include <thread>

namespace superodom {
namespace {

constexpr sod_time_ns kImuPeriod = 5'000'000;  // 200 Hz
constexpr int kWheelEvery = 20;                // 10 Hz

// The IMU at rest, a wheel sensor at rest reporting a zero twist: after the static start each
// pair of wheel messages is a relative-pose factor, so the window solves at 10 Hz.
Deployment restingRobot(double wheel_time_offset_s = 0.0) {
  const std::string plugins = std::string(SUPERODOM_BINARY_DIR) + "/lib/superodom/plugins";
  const std::string text = R"({
    "name": "resting_robot",
    "source": {"type": "ros", "topics": {"/imu": "imu", "/odom": "wheel"}},
    "imu": {"sensor": "imu", "noise": {"gyro_noise_density": 0.001, "acc_noise_density": 0.02,
            "gyro_random_walk": 0.0001, "acc_random_walk": 0.001}},
    "sensors": {"wheel": {"T_B_S": {"translation": [0, 0, 0], "rotation_xyzw": [0, 0, 0, 1]},
                          "time_offset_s": )" +
                           std::to_string(wheel_time_offset_s) + R"(}},
    "plugins": [{"name": "wheel", "library": "wheel", "inputs": ["wheel"]}],
    "plugin_paths": [")" + plugins +
                           R"("],
    "estimator": {"mode": "realtime", "window_size": 10}
  })";
  return parseDeployment(text, "(test deployment)", ".");
}

class Stream {
 public:
  // From `slip_from` on, the wheels report 0.5 m/s forward while the IMU stays at rest (they
  // spin): the wheel plugin's slip check inflates its factors by how far they disagree with the
  // host's IMU prediction.
  explicit Stream(sod_time_ns slip_from = INT64_MAX) : slip_from_(slip_from) {}
  Measurement next() {
    Measurement m;
    if (wheel_due_) {
      wheel_due_ = false;
      m.kind = SOD_MEAS_WHEEL;
      m.sensor = "wheel";
      m.t = t_;
      m.wheel.kind = SOD_WHEEL_BODY_TWIST;
      if (t_ >= slip_from_) m.wheel.linear[0] = 0.5;
      for (int i = 0; i < 6; ++i) m.wheel.covariance[7 * i] = 1e-4;
      return m;
    }
    t_ += kImuPeriod;
    m.kind = SOD_MEAS_IMU;
    m.sensor = "imu";
    m.t = t_;
    std::normal_distribution<double> acc(0.0, 0.01), gyro(0.0, 0.001);
    for (int i = 0; i < 3; ++i) {
      m.imu.acc[i] = acc(rng_) + (i == 2 ? 9.81 : 0.0);
      m.imu.gyro[i] = gyro(rng_);
    }
    wheel_due_ = ++samples_ % kWheelEvery == 0;
    return m;
  }
  uint64_t samples() const { return samples_; }

 private:
  sod_time_ns slip_from_;
  std::mt19937 rng_{7};
  sod_time_ns t_ = 1'000'000'000;
  uint64_t samples_ = 0;
  bool wheel_due_ = false;
};

// Pushes `m`, then waits until the core is less than `behind` samples behind (or `stop`): the
// input of a robot, which comes at its own pace, not as fast as this loop can push.
void pushAtCorePace(
    Pipeline& p, const Measurement& m, const Stream& in,
    const std::function<bool()>& stop = [] { return false; }, uint64_t behind = 20) {
  p.push(m);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (p.coreStats().steps + behind < in.samples() && !stop() &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::microseconds(100));
}

// Waits until the core has stepped every sample pushed so far.
void catchUp(Pipeline& p, const Stream& in) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (p.coreStats().steps < in.samples() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(p.coreStats().steps, in.samples());
}

TEST(PipelineRealtime, ImuStatesKeepFlowingWhileTheWindowSolves) {
  PipelineOptions opt;
  opt.rate = 1.0;  // paced real time: the core thread steps and solves
  Pipeline p(restingRobot(), opt);
  ASSERT_TRUE(p.realtime());

  // The third solve is held open until the test has pushed 1.5 s more input.
  std::mutex mu;
  std::condition_variable cv;
  bool held = false, release = false, timed_out = false;
  std::atomic<int> solves{0};
  p.estimator().setSolveHook([&] {
    if (++solves != 3) return;
    std::unique_lock<std::mutex> lk(mu);
    held = true;
    cv.notify_all();
    // Bounded, so that a pipeline that blocks the pushing thread fails instead of hanging.
    timed_out = !cv.wait_for(lk, std::chrono::seconds(60), [&] { return release; });
  });
  std::atomic<uint64_t> states{0}, keyframes{0};
  sod_time_ns last_state_t = 0;
  PipelineCallbacks cb;
  cb.imu_state = [&](const NavState& x, const Matrix15d&, const Eigen::Vector3d&, int64_t) {
    EXPECT_GT(x.t, last_state_t);
    last_state_t = x.t;
    ++states;
  };
  cb.keyframe = [&](const KeyframeRecord&, uint64_t) { ++keyframes; };
  p.setCallbacks(cb);
  p.start();

  Stream in;
  auto isHeld = [&] {
    std::lock_guard<std::mutex> lk(mu);
    return held;
  };
  // Up to the held solve (the static start takes 1 s, then a factor every 0.1 s).
  while (!isHeld() && in.samples() < 200 * 30) pushAtCorePace(p, in.next(), in, isHeld);
  ASSERT_TRUE(isHeld()) << "no third solve after " << in.samples() << " IMU samples";

  // While the core is inside the solve: every IMU push emits its state before it returns, and
  // the wheel pushes return too.
  const uint64_t keyframes_before = keyframes.load();
  for (int i = 0; i < 300 + 300 / kWheelEvery; ++i) {
    const Measurement m = in.next();
    const bool imu = m.kind == SOD_MEAS_IMU;
    const uint64_t before = states.load();
    p.push(m);
    if (imu) {
      ASSERT_EQ(states.load(), before + 1) << "sample " << i << " during the solve";
    }
  }
  EXPECT_EQ(solves.load(), 3);
  EXPECT_EQ(keyframes.load(), keyframes_before);  // the core is still inside that solve
  {
    std::lock_guard<std::mutex> lk(mu);
    release = true;
  }
  cv.notify_all();
  // The core catches up: the 1.5 s queued behind the held solve are more than kMaxCoreLagNs,
  // so they are stepped together, with one solve. (Waiting here keeps the core less than
  // kMaxCommitHoldNs behind, so that no wheel message is skipped however slow the machine.)
  ASSERT_NO_FATAL_FAILURE(catchUp(p, in));

  // Two more seconds, then the end: every sample stepped, every wheel factor in its place.
  for (int i = 0; i < 400 + 400 / kWheelEvery; ++i) pushAtCorePace(p, in.next(), in);
  p.finish();
  EXPECT_FALSE(timed_out);
  const Pipeline::CoreStats st = p.coreStats();
  EXPECT_EQ(st.steps, in.samples());
  EXPECT_GE(st.merged_steps, 250u);
  EXPECT_GE(st.max_lag_s, 1.4);
  EXPECT_EQ(st.skipped_behind.count("wheel"), 0u);
  EXPECT_GT(solves.load(), 15);
  const FactorCounts fc = p.estimator().factorCounts().at("wheel");
  EXPECT_GT(fc.accepted, 30u);
  EXPECT_EQ(fc.rejected.count("late"), 0u);
  EXPECT_EQ(fc.submitted, fc.accepted + fc.rejectedTotal());
  // One state per integrated sample, and the initial state of the static start.
  EXPECT_EQ(states.load(), p.estimator().imuSamplesUsed() + 1);
  EXPECT_GT(keyframes.load(), 30u);
}

// A measurement that reaches the pipeline more than kMaxCommitHoldNs after the IMU has passed
// its stamp is not processed (its factor could not be placed): counted per plugin, with a health
// event when the skipping starts and one when the plugin gets a timely measurement again.
TEST(PipelineRealtime, MeasurementsFarBehindTheImuAreSkippedAndCounted) {
  PipelineOptions opt;
  opt.rate = 1.0;
  Pipeline p(restingRobot(), opt);
  p.start();
  Stream in;
  std::vector<Measurement> held_back;
  // Five seconds; the wheel messages of seconds 3 to 3.5 are held back.
  while (in.samples() < 200 * 5) {
    Measurement m = in.next();
    if (m.kind == SOD_MEAS_WHEEL && m.t >= 3'000'000'000 && m.t < 3'500'000'000) {
      held_back.push_back(m);
      continue;
    }
    pushAtCorePace(p, m, in);
  }
  // IMU only for 0.1 s (the last wheel message is released and processed), then the held-back
  // ones arrive, 2.5 s late; then a timely one.
  auto imuOnly = [&](int n) {
    for (int i = 0; i < n;) {
      Measurement m = in.next();
      if (m.kind != SOD_MEAS_IMU) continue;
      pushAtCorePace(p, m, in);
      ++i;
    }
  };
  imuOnly(20);
  for (const auto& m : held_back) p.push(m);
  imuOnly(20);
  ASSERT_NO_FATAL_FAILURE(catchUp(p, in));
  const Pipeline::CoreStats st = p.coreStats();
  ASSERT_EQ(st.skipped_behind.count("wheel"), 1u);
  EXPECT_EQ(st.skipped_behind.at("wheel"), held_back.size());
  Measurement timely;
  do timely = in.next();
  while (timely.kind != SOD_MEAS_WHEEL);
  p.push(timely);
  imuOnly(20);
  p.finish();
  EXPECT_EQ(p.coreStats().skipped_behind.at("wheel"), held_back.size());
  int started = 0, ended = 0;
  for (const auto& e : p.estimator().healthEvents()) {
    if (e.module != "pipeline" || e.reason.find("plugin wheel") == std::string::npos) continue;
    started += e.state == "degraded";
    ended += e.state == "ok";
  }
  EXPECT_EQ(started, 1);
  EXPECT_EQ(ended, 1);
}

// A sensor the deployment declares late (the Husky's wheel twist, time offset -0.3 s) arrives
// that much IMU time after its host stamp. The core steps that far behind the IMU, so it finds
// each such message where replay's time-sorted input has it: the same plugin calls with the same
// host predictions, the same solves, the same keyframes to the last bit. (Were the message
// processed when it arrives, the wheel plugin's slip check, whose inflation follows the
// disagreement with the prediction, would see a newer estimate than in replay.)
TEST(PipelineRealtime, ALateSensorSeesTheSameStepsAsInReplay) {
  struct Run {
    std::vector<KeyframeRecord> keyframes;
    FactorCounts wheel;
  };
  auto run = [](bool live) {
    Deployment d = restingRobot(-0.3);
    d.estimator.mode = live ? "realtime" : "replay";
    PipelineOptions opt;
    opt.rate = 1.0;
    Pipeline p(d, opt);
    Run r;
    std::mutex mu;
    PipelineCallbacks cb;
    cb.keyframe = [&](const KeyframeRecord& k, uint64_t) {
      std::lock_guard<std::mutex> lk(mu);
      r.keyframes.push_back(k);
    };
    p.setCallbacks(cb);
    p.start();
    Stream in(5'000'000'000);
    std::deque<Measurement> late;  // live: a wheel message arrives 0.28 s of IMU after its stamp
    while (in.samples() < 200 * 8) {
      Measurement m = in.next();
      if (!live) {
        p.push(m);
        continue;
      }
      if (m.kind == SOD_MEAS_WHEEL) {
        late.push_back(m);
        continue;
      }
      // The core steps 0.3 s (60 samples) behind the IMU here.
      pushAtCorePace(
          p, m, in, [] { return false; }, 80);
      while (!late.empty() && late.front().t + 280'000'000 <= m.t) {
        p.push(late.front());
        late.pop_front();
      }
    }
    for (const auto& m : late) p.push(m);
    p.finish();
    std::lock_guard<std::mutex> lk(mu);
    r.wheel = p.estimator().factorCounts().at("wheel");
    if (live) {
      EXPECT_EQ(p.coreStats().merged_steps, 0u);
    }
    return r;
  };
  const Run replay = run(false), live = run(true);
  ASSERT_GT(replay.keyframes.size(), 50u);
  ASSERT_EQ(live.keyframes.size(), replay.keyframes.size());
  for (size_t i = 0; i < replay.keyframes.size(); ++i) {
    const NavState &a = replay.keyframes[i].state, &b = live.keyframes[i].state;
    ASSERT_EQ(a.t, b.t) << i;
    EXPECT_EQ(a.p_W, b.p_W) << i;
    EXPECT_EQ(a.v_W, b.v_W) << i;
    EXPECT_EQ(a.q_WB.coeffs(), b.q_WB.coeffs()) << i;
    EXPECT_EQ(a.b_g, b.b_g) << i;
    EXPECT_EQ(replay.keyframes[i].covariance, live.keyframes[i].covariance) << i;
  }
  EXPECT_EQ(live.wheel.accepted, replay.wheel.accepted);
  EXPECT_EQ(live.wheel.submitted, replay.wheel.submitted);
}

}  // namespace
}  // namespace superodom
