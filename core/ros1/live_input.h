// Real-time input bookkeeping of the live node, free of ROS so that it is unit-tested directly:
// the IMU order gate, the clock-jump detector, the staleness of each sensor, and the latency
// histogram. None of them allocates per sample: memory stays flat over a long run.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace superodom::ros1 {

// Decides what to do with each IMU message by its stamp (sensor clock [ns]):
//  - later than the previous accepted one: accepted;
//  - equal: a duplicate, dropped;
//  - earlier by at most `jump_back_ns`: out of order, dropped (the estimator integrates forward);
//  - earlier by more: the stream restarted (a bag played again): the caller resets.
class ImuOrderGate {
 public:
  enum class Verdict { kAccept, kDuplicate, kOutOfOrder, kJumpBack };
  explicit ImuOrderGate(int64_t jump_back_ns) : jump_back_ns_(jump_back_ns) {}
  Verdict check(int64_t t);
  void reset() { have_ = false; }
  uint64_t accepted() const { return accepted_; }
  uint64_t duplicates() const { return duplicates_; }
  uint64_t outOfOrder() const { return out_of_order_; }
  int64_t last() const { return last_; }

 private:
  int64_t jump_back_ns_;
  bool have_ = false;
  int64_t last_ = 0;
  uint64_t accepted_ = 0, duplicates_ = 0, out_of_order_ = 0;
};

// Follows /clock: true when the clock moved back by more than the threshold from the newest
// time seen since the last reset (rosbag play restarted or looped). Small steps back (jitter of
// a republished clock) are ignored.
class ClockJumpDetector {
 public:
  explicit ClockJumpDetector(int64_t threshold_ns) : threshold_ns_(threshold_ns) {}
  bool jumpedBack(int64_t t);
  // Starts over at `t` (after a reset caused by any stream).
  void restartAt(int64_t t) {
    newest_ = t;
    have_ = true;
  }
  int64_t newest() const { return newest_; }

 private:
  int64_t threshold_ns_;
  bool have_ = false;
  int64_t newest_ = 0;
};

// A sensor is stale when the IMU has moved on by more than `timeout_ns` since the sensor's
// newest stamp (IMU time, not wall time: a paused bag is not a fault). Each transition
// (fresh -> stale, stale -> fresh) is reported once.
class StaleTracker {
 public:
  explicit StaleTracker(int64_t timeout_ns) : timeout_ns_(timeout_ns) {}
  // A message of this sensor with stamp t. Returns true when the sensor was stale (recovered).
  bool message(int64_t t);
  // The IMU reached t. Returns true when the sensor just became stale.
  bool imuAt(int64_t t);
  bool stale() const { return stale_; }
  bool seen() const { return have_; }
  int64_t last() const { return last_; }
  void reset() { have_ = stale_ = false; }

 private:
  int64_t timeout_ns_;
  bool have_ = false, stale_ = false;
  int64_t last_ = 0;
};

// Latency samples in fixed bins: 1 us wide up to 20 ms, 100 us up to 1 s, 10 ms up to 100 s,
// then one overflow bin. Quantiles are exact to the bin width; memory is constant (240 kB).
class LatencyHistogram {
 public:
  LatencyHistogram();
  void add(int64_t ns);
  uint64_t count() const { return count_; }
  // q in [0, 1]; the upper edge of the bin holding the q-quantile [ms] (0 with no samples).
  double quantileMs(double q) const;
  double maxMs() const { return static_cast<double>(max_ns_) * 1e-6; }
  double meanMs() const;

 private:
  std::vector<uint64_t> bins_;
  uint64_t count_ = 0;
  int64_t max_ns_ = 0;
  double sum_ns_ = 0.0;
};

}  // namespace superodom::ros1
