#include "core/estimator/timing_sketch.h"

#include <algorithm>
#include <cmath>

namespace superodom {
namespace {

// Bin b holds [kLowMs * kRatio^b, kLowMs * kRatio^(b+1)); bin 0 also everything below, the last
// bin everything above kHighMs.
constexpr double kLowMs = 1e-4;  // 100 ns
constexpr double kHighMs = 1e6;  // 1000 s
constexpr double kRatio = 1.01;

size_t binCount() {
  static const size_t n =
      static_cast<size_t>(std::ceil(std::log(kHighMs / kLowMs) / std::log(kRatio))) + 1;
  return n;
}

size_t binOf(double ms) {
  if (!(ms > kLowMs)) return 0;
  const double b = std::floor(std::log(ms / kLowMs) / std::log(kRatio));
  return std::min(binCount() - 1, static_cast<size_t>(b));
}

double centreOf(size_t bin) { return kLowMs * std::pow(kRatio, static_cast<double>(bin) + 0.5); }

}  // namespace

void TimingSketch::add(double ms) {
  if (!std::isfinite(ms)) return;
  if (count_ == 0) min_ = max_ = ms;
  min_ = std::min(min_, ms);
  max_ = std::max(max_, ms);
  sum_ += ms;
  ++count_;
  if (count_ <= kExact) {
    exact_.push_back(ms);
    return;
  }
  if (bins_.empty()) {
    bins_.assign(binCount(), 0);
    for (double v : exact_) ++bins_[binOf(v)];
    exact_.clear();
    exact_.shrink_to_fit();
  }
  ++bins_[binOf(ms)];
}

double TimingSketch::quantile(double q) const {
  if (count_ == 0) return 0.0;
  // Nearest rank: the smallest value with at least ceil(q n) values at or below it.
  const size_t rank =
      std::max<size_t>(1, static_cast<size_t>(std::ceil(q * static_cast<double>(count_))));
  if (bins_.empty()) {
    std::vector<double> s = exact_;
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(rank - 1), s.end());
    return s[rank - 1];
  }
  uint64_t seen = 0;
  for (size_t b = 0; b < bins_.size(); ++b) {
    seen += bins_[b];
    if (seen >= rank) return b + 1 == bins_.size() ? max_ : std::clamp(centreOf(b), min_, max_);
  }
  return max_;
}

TimingStats TimingSketch::stats() const {
  TimingStats st;
  st.count = count_;
  if (count_ == 0) return st;
  st.median = quantile(0.5);
  st.p95 = quantile(0.95);
  st.max = max_;
  st.mean = sum_ / static_cast<double>(count_);
  return st;
}

}  // namespace superodom
