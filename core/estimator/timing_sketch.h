// Wall-clock durations of one module in bounded memory, for report.json's timing_ms: count, max
// and mean are exact; the median and the 95th percentile are exact (nearest rank) while at most
// kExact durations have been added, and afterwards come from a histogram with logarithmic bins
// 1 % wide (the bin's geometric centre, so within 0.5 % of the exact value, clamped to the
// exact min and max; durations beyond 1000 s count as the maximum, below 100 ns as the first
// bin). A run of any length therefore keeps a few tens of kB per module instead of every sample.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace superodom {

// Median, 95th percentile, max of a series [ms] (nearest-rank).
struct TimingStats {
  double median = 0, p95 = 0, max = 0, mean = 0;
  size_t count = 0;
};

class TimingSketch {
 public:
  static constexpr size_t kExact = 1024;
  void add(double ms);
  TimingStats stats() const;
  size_t count() const { return count_; }

 private:
  double quantile(double q) const;
  std::vector<double> exact_;   // the first kExact durations
  std::vector<uint64_t> bins_;  // every duration, once there are more than kExact
  size_t count_ = 0;
  double min_ = 0, max_ = 0, sum_ = 0;
};

}  // namespace superodom
