// report.json's timing statistics in bounded memory: exact (nearest rank) up to
// TimingSketch::kExact durations, within the histogram's half bin (0.5 %) beyond, count and max
// always exact.
#include "core/estimator/timing_sketch.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace superodom {
namespace {

double nearestRank(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const size_t k = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, k == 0 ? 0 : k - 1)];
}

std::vector<double> durations(size_t n, unsigned seed) {
  // Log-normal around 2 ms with a tail, as a solve's durations look.
  std::mt19937 rng(seed);
  std::lognormal_distribution<double> d(std::log(2.0), 0.8);
  std::vector<double> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

TEST(TimingSketch, ExactUpToItsExactCount) {
  const std::vector<double> v = durations(TimingSketch::kExact, 1);
  TimingSketch s;
  for (double x : v) s.add(x);
  const TimingStats st = s.stats();
  EXPECT_EQ(st.count, v.size());
  EXPECT_EQ(st.median, nearestRank(v, 0.5));
  EXPECT_EQ(st.p95, nearestRank(v, 0.95));
  EXPECT_EQ(st.max, *std::max_element(v.begin(), v.end()));
}

TEST(TimingSketch, WithinHalfAPercentBeyondAndCountAndMaxExact) {
  const std::vector<double> v = durations(500000, 2);
  TimingSketch s;
  for (double x : v) s.add(x);
  const TimingStats st = s.stats();
  EXPECT_EQ(st.count, v.size());
  EXPECT_EQ(st.max, *std::max_element(v.begin(), v.end()));
  EXPECT_NEAR(st.median, nearestRank(v, 0.5), 0.005 * nearestRank(v, 0.5));
  EXPECT_NEAR(st.p95, nearestRank(v, 0.95), 0.005 * nearestRank(v, 0.95));
  double sum = 0;
  for (double x : v) sum += x;
  EXPECT_NEAR(st.mean, sum / static_cast<double>(v.size()), 1e-9 * sum);
}

TEST(TimingSketch, ExtremesAndNonFiniteValues) {
  TimingSketch s;
  EXPECT_EQ(s.stats().count, 0u);
  EXPECT_EQ(s.stats().median, 0.0);
  for (int i = 0; i < 2000; ++i) s.add(i % 2 ? 0.0 : 5e6);  // below and above the bins' range
  s.add(std::nan(""));                                      // not counted
  const TimingStats st = s.stats();
  EXPECT_EQ(st.count, 2000u);
  EXPECT_LT(st.median, 2e-4);  // the lowest bin: below 100 ns
  EXPECT_EQ(st.p95, 5e6);      // the overflow bin: the exact maximum
  EXPECT_EQ(st.max, 5e6);
}

}  // namespace
}  // namespace superodom
