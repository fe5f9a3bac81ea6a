// The live node's input bookkeeping without ROS: IMU order gate, clock-jump detector, sensor
// staleness, latency quantiles.
#include "core/ros1/live_input.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

using superodom::ros1::ClockJumpDetector;
using superodom::ros1::ImuOrderGate;
using superodom::ros1::LatencyHistogram;
using superodom::ros1::StaleTracker;
using V = ImuOrderGate::Verdict;

TEST(ImuOrderGate, DropsDuplicatesAndLateSamplesAndCountsThem) {
  ImuOrderGate g(500000000);  // 0.5 s
  EXPECT_EQ(g.check(1000), V::kAccept);
  EXPECT_EQ(g.check(2000), V::kAccept);
  EXPECT_EQ(g.check(2000), V::kDuplicate);
  EXPECT_EQ(g.check(1500), V::kOutOfOrder);  // behind the newest: dropped
  EXPECT_EQ(g.check(3000), V::kAccept);
  EXPECT_EQ(g.accepted(), 3u);
  EXPECT_EQ(g.duplicates(), 1u);
  EXPECT_EQ(g.outOfOrder(), 1u);
  EXPECT_EQ(g.last(), 3000);
}

TEST(ImuOrderGate, AJumpBackBeyondTheThresholdIsARestartNotADrop) {
  ImuOrderGate g(500000000);
  g.check(10'000'000'000);
  EXPECT_EQ(g.check(9'600'000'000), V::kOutOfOrder);  // 0.4 s back
  EXPECT_EQ(g.check(9'400'000'000), V::kJumpBack);    // 0.6 s back
  EXPECT_EQ(g.outOfOrder(), 1u);
  g.reset();
  EXPECT_EQ(g.check(9'400'000'000), V::kAccept);
  EXPECT_EQ(g.accepted(), 2u);  // counts survive a reset
}

TEST(ClockJumpDetector, IgnoresJitterAndFiresOnARestart) {
  ClockJumpDetector c(500000000);
  EXPECT_FALSE(c.jumpedBack(100'000'000'000));
  EXPECT_FALSE(c.jumpedBack(100'010'000'000));
  EXPECT_FALSE(c.jumpedBack(100'005'000'000));  // 5 ms back: republished clock jitter
  EXPECT_EQ(c.newest(), 100'010'000'000);
  EXPECT_TRUE(c.jumpedBack(90'000'000'000));
  c.restartAt(90'000'000'000);
  EXPECT_FALSE(c.jumpedBack(90'010'000'000));
}

TEST(StaleTracker, ReportsEachTransitionOnceOnImuTime) {
  StaleTracker s(1'000'000'000);
  EXPECT_FALSE(s.imuAt(5'000'000'000));  // never seen: not stale
  EXPECT_FALSE(s.message(1'000'000'000));
  EXPECT_FALSE(s.imuAt(1'900'000'000));
  EXPECT_TRUE(s.imuAt(2'100'000'000));  // 1.1 s of IMU time without a message
  EXPECT_TRUE(s.stale());
  EXPECT_FALSE(s.imuAt(3'000'000'000));   // reported once
  EXPECT_TRUE(s.message(3'000'000'000));  // recovered
  EXPECT_FALSE(s.stale());
  EXPECT_FALSE(s.imuAt(3'500'000'000));
}

TEST(LatencyHistogram, QuantilesWithinOneBinOfTheExactOnes) {
  LatencyHistogram h;
  EXPECT_EQ(h.quantileMs(0.5), 0.0);
  std::mt19937 rng(7);
  std::lognormal_distribution<double> d(std::log(300e3), 0.6);  // ~0.3 ms median [ns]
  std::vector<int64_t> v;
  for (int i = 0; i < 20000; ++i) {
    const int64_t ns = static_cast<int64_t>(d(rng));
    v.push_back(ns);
    h.add(ns);
  }
  std::sort(v.begin(), v.end());
  for (double q : {0.5, 0.9, 0.99}) {
    const double exact = v[static_cast<size_t>(std::ceil(q * v.size())) - 1] * 1e-6;
    const double bin = exact < 20.0 ? 1e-3 : exact < 1000.0 ? 0.1 : 10.0;
    EXPECT_GE(h.quantileMs(q), exact) << q;
    EXPECT_LE(h.quantileMs(q), exact + bin) << q;
  }
  EXPECT_EQ(h.count(), 20000u);
  EXPECT_DOUBLE_EQ(h.maxMs(), v.back() * 1e-6);
  h.add(5'000'000'000);  // 5 s: a 10 ms bin
  EXPECT_DOUBLE_EQ(h.quantileMs(1.0), 5000.0);
  h.add(200'000'000'000);  // beyond the last bin: the overflow bin, reported as the max
  EXPECT_DOUBLE_EQ(h.quantileMs(1.0), 200000.0);
}
