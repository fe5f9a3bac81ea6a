#include "core/ros1/live_input.h"

#include <algorithm>
#include <cmath>

namespace superodom::ros1 {

ImuOrderGate::Verdict ImuOrderGate::check(int64_t t) {
  if (have_) {
    if (t == last_) {
      ++duplicates_;
      return Verdict::kDuplicate;
    }
    if (t < last_) {
      if (last_ - t > jump_back_ns_) return Verdict::kJumpBack;
      ++out_of_order_;
      return Verdict::kOutOfOrder;
    }
  }
  have_ = true;
  last_ = t;
  ++accepted_;
  return Verdict::kAccept;
}

bool ClockJumpDetector::jumpedBack(int64_t t) {
  if (!have_) {
    restartAt(t);
    return false;
  }
  if (t < newest_ - threshold_ns_) return true;
  newest_ = std::max(newest_, t);
  return false;
}

bool StaleTracker::message(int64_t t) {
  const bool recovered = stale_;
  last_ = have_ ? std::max(last_, t) : t;
  have_ = true;
  stale_ = false;
  return recovered;
}

bool StaleTracker::imuAt(int64_t t) {
  if (!have_ || stale_) return false;
  if (t - last_ > timeout_ns_) {
    stale_ = true;
    return true;
  }
  return false;
}

namespace {
// Three tiers of bins: 1 us up to 20 ms, 100 us up to 1 s, 10 ms up to 100 s; one overflow bin.
constexpr int64_t kFineNs = 1000;
constexpr int64_t kFineEnd = 20000000;
constexpr int64_t kMidNs = 100000;
constexpr int64_t kMidEnd = 1000000000;
constexpr int64_t kCoarseNs = 10000000;
constexpr int64_t kCoarseEnd = 100000000000;
constexpr size_t kFineBins = kFineEnd / kFineNs;
constexpr size_t kMidBins = (kMidEnd - kFineEnd) / kMidNs;
constexpr size_t kCoarseBins = (kCoarseEnd - kMidEnd) / kCoarseNs;
constexpr size_t kBins = kFineBins + kMidBins + kCoarseBins + 1;

size_t binOf(int64_t ns) {
  if (ns < 0) ns = 0;
  if (ns < kFineEnd) return static_cast<size_t>(ns / kFineNs);
  if (ns < kMidEnd) return kFineBins + static_cast<size_t>((ns - kFineEnd) / kMidNs);
  if (ns < kCoarseEnd)
    return kFineBins + kMidBins + static_cast<size_t>((ns - kMidEnd) / kCoarseNs);
  return kBins - 1;
}

double upperEdgeMs(size_t bin) {
  if (bin < kFineBins) return static_cast<double>((bin + 1) * kFineNs) * 1e-6;
  bin -= kFineBins;
  if (bin < kMidBins) return static_cast<double>(kFineEnd + (bin + 1) * kMidNs) * 1e-6;
  bin -= kMidBins;
  return static_cast<double>(kMidEnd + (bin + 1) * kCoarseNs) * 1e-6;
}
}  // namespace

LatencyHistogram::LatencyHistogram() : bins_(kBins, 0) {}

void LatencyHistogram::add(int64_t ns) {
  ++bins_[binOf(ns)];
  ++count_;
  max_ns_ = std::max(max_ns_, ns);
  sum_ns_ += static_cast<double>(ns);
}

double LatencyHistogram::quantileMs(double q) const {
  if (count_ == 0) return 0.0;
  q = std::clamp(q, 0.0, 1.0);
  // The smallest bin whose cumulative count reaches ceil(q * n) (at least the first sample).
  const uint64_t rank = std::max<uint64_t>(1, static_cast<uint64_t>(std::ceil(q * count_)));
  uint64_t seen = 0;
  for (size_t b = 0; b < bins_.size(); ++b) {
    seen += bins_[b];
    if (seen >= rank) return b + 1 == bins_.size() ? maxMs() : std::min(upperEdgeMs(b), maxMs());
  }
  return maxMs();
}

double LatencyHistogram::meanMs() const {
  return count_ ? sum_ns_ / static_cast<double>(count_) * 1e-6 : 0.0;
}

}  // namespace superodom::ros1
