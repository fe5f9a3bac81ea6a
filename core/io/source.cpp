#include "core/io/source.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/io/euroc_source.h"
#include "core/io/rosbag_source.h"
#include "core/ros2/rosbag2_source.h"

namespace superodom {
namespace {
constexpr sod_time_ns kStereoTolerance = 1000000;  // 1 ms: the two shutters of one stereo frame
constexpr size_t kMaxEvents = 200;

sod_time_ns secondsToNs(double s) { return static_cast<sod_time_ns>(std::llround(s * 1e9)); }

// a + b without wrapping (stamps come from files; garbage must not overflow the comparisons).
sod_time_ns addSat(sod_time_ns a, sod_time_ns b) {
  sod_time_ns r;
  if (__builtin_add_overflow(a, b, &r))
    return b > 0 ? std::numeric_limits<sod_time_ns>::max()
                 : std::numeric_limits<sod_time_ns>::min();
  return r;
}

std::string fmtSeconds(double s) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.3f", s);
  return buf;
}

double nsToSeconds(sod_time_ns a, sod_time_ns b) {  // a - b [s], without integer overflow
  return (static_cast<double>(a) - static_cast<double>(b)) * 1e-9;
}
}  // namespace

uint64_t StreamStats::droppedTotal() const {
  uint64_t n = 0;
  for (const auto& [reason, k] : dropped) n += k;
  return n;
}

Source::~Source() = default;

std::string Source::typeNamesOf(uint32_t kinds) const {
  static const std::pair<uint32_t, const char*> names[] = {
      {SOD_MEAS_IMU, "imu"},     {SOD_MEAS_POINT_CLOUD, "point_cloud"},
      {SOD_MEAS_IMAGE, "image"}, {SOD_MEAS_WHEEL, "wheel"},
      {SOD_MEAS_GNSS, "gnss"},   {SOD_MEAS_GENERIC, "generic"}};
  std::string s;
  for (const auto& [bit, name] : names)
    if (kinds & bit) s += (s.empty() ? "" : " or ") + std::string(name) + " measurements";
  return s.empty() ? "nothing" : s;
}

std::unique_ptr<Source> makeSource(const SourceConfig& cfg,
                                   const std::map<std::string, double>& time_offset_s_by_sensor) {
  if (cfg.type == "rosbag") return makeRosbagSource(cfg, time_offset_s_by_sensor);
  if (cfg.type == "rosbag2") return makeRosbag2Source(cfg, time_offset_s_by_sensor);
  if (cfg.type == "euroc") return makeEurocSource(cfg, time_offset_s_by_sensor);
  throw ConfigError("source.type: unknown source type '" + cfg.type +
                    "' (expected rosbag, rosbag2 or euroc)");
}

OrderedSource::OrderedSource(const SourceConfig& cfg,
                             const std::map<std::string, double>& offsets_s)
    : cfg_(cfg) {
  for (const auto& [name, s] : offsets_s) offsets_ns_[name] = secondsToNs(s);
  for (const auto& [left, right] : cfg.stereo_pairs) right_to_left_[right] = left;
  if (!(cfg.reorder_window_s >= 0.0)) {
    throw ConfigError("source.reorder_window_s: must be >= 0");
  }
  window_ns_ = secondsToNs(cfg.reorder_window_s);
  if (!(cfg.max_time_jump_s >= 0.0) || !std::isfinite(cfg.max_time_jump_s)) {
    throw ConfigError("source.max_time_jump_s: must be a finite number >= 0");
  }
  jump_ns_ = secondsToNs(cfg.max_time_jump_s);
  sod_time_ns lo = 0, hi = 0;
  for (const auto& [name, ns] : offsets_ns_) {
    lo = std::min(lo, ns);
    hi = std::max(hi, ns);
  }
  horizon_ns_ = window_ns_ + (hi - lo);
}

void OrderedSource::initCrop() {
  crop_begin_ = cfg_.start_offset_s > 0.0 ? startTime() + secondsToNs(cfg_.start_offset_s)
                                          : std::numeric_limits<sod_time_ns>::min();
  crop_end_ = cfg_.duration_s > 0.0
                  ? startTime() + secondsToNs(std::max(0.0, cfg_.start_offset_s) + cfg_.duration_s)
                  : std::numeric_limits<sod_time_ns>::max();
}

std::string OrderedSource::rightOf(const std::string& left) const {
  const auto it = cfg_.stereo_pairs.find(left);
  return it == cfg_.stereo_pairs.end() ? std::string() : it->second;
}

void OrderedSource::logEvent(const std::string& what) {
  if (stats_.events.size() < kMaxEvents) {
    stats_.events.push_back(what);
  } else if (stats_.events.size() == kMaxEvents) {
    stats_.events.push_back("(further events not logged)");
  }
}

void OrderedSource::countMalformed(const std::string& sensor) {
  ++stats_.malformed;
  auto& st = stats_.streams[sensor];
  ++st.read;
  ++st.dropped["malformed"];
}

void OrderedSource::countSkipped(const std::string& sensor, const std::string& reason) {
  auto& st = stats_.streams[sensor];
  ++st.read;
  ++st.dropped[reason];
}

// Counts a dropped measurement on its stream (both streams for a merged stereo pair).
void OrderedSource::drop(const Measurement& m, const std::string& reason) {
  ++stats_.streams[m.sensor].dropped[reason];
  if (m.kind == SOD_MEAS_IMAGE && m.images.size() == 2) {
    const std::string right = rightOf(m.sensor);
    if (!right.empty()) ++stats_.streams[right].dropped[reason];
  }
}

void OrderedSource::push(std::shared_ptr<Measurement> m) {
  if (m->t < crop_begin_ || m->t > crop_end_) {
    drop(*m, "outside_crop");
    return;
  }
  if (m->t < last_out_) {
    // Older than something already delivered: the reorder window was too small for it.
    ++stats_.dropped_out_of_order;
    drop(*m, "out_of_order");
    logEvent("dropped out-of-order " + m->sensor + " measurement at t=" + std::to_string(m->t) +
             " ns, " + std::to_string((last_out_ - m->t) / 1000000) +
             " ms behind the stream (reorder horizon " + std::to_string(horizon_ns_ / 1000000) +
             " ms)");
    return;
  }
  if (m->t < newest_in_) ++stats_.reordered;
  newest_in_ = std::max(newest_in_, m->t);
  heap_.push_back({m->t, seq_++, std::move(m)});
  std::push_heap(heap_.begin(), heap_.end(), Later{});
}

// Pairs stereo halves whose stamps agree within kStereoTolerance; a half that stays unmatched
// while the stream has moved on by more than the reorder window is dropped.
void OrderedSource::flushStereo(bool all) {
  for (int side = 0; side < 2; ++side) {
    for (auto& [left, list] : pending_[side]) {
      auto keep = list.begin();
      for (auto it = list.begin(); it != list.end(); ++it) {
        if (all || (*it)->t + horizon_ns_ + kStereoTolerance < newest_in_) {
          ++stats_.unpaired_stereo;
          drop(**it, "unpaired_stereo");
          logEvent("stereo image of " + left + (side ? " (right)" : " (left)") +
                   " at t=" + std::to_string((*it)->t) + " ns has no partner within 1 ms: dropped");
        } else {
          *keep++ = *it;
        }
      }
      list.erase(keep, list.end());
    }
  }
}

bool OrderedSource::plausible(const StreamClock& c, sod_time_ns t) const {
  if (input_clock_ == INT64_MIN) return true;            // the first sample defines the clock
  if (t > addSat(input_clock_, jump_ns_)) return false;  // ahead of every stream
  const sod_time_ns own = c.newest != INT64_MIN ? c.newest : input_clock_;
  return t >= addSat(own, -jump_ns_);  // far behind its own stream (or, if new, the input)
}

void OrderedSource::dropHeld(StreamClock& c, size_t n, const std::string& reason) {
  n = std::min(n, c.held.size());
  if (n == 0) return;
  const Measurement& first = *c.held.front();
  if (reason == "time_jump") {
    logEvent("dropped " + std::to_string(n) + " " + first.sensor +
             " measurement(s) from t=" + std::to_string(first.t) + " ns: stamped " +
             fmtSeconds(nsToSeconds(first.t, c.newest != INT64_MIN ? c.newest : input_clock_)) +
             " s from the stream's clock (t=" + std::to_string(input_clock_) +
             " ns on the input; max_time_jump_s " + fmtSeconds(jump_ns_ * 1e-9) + ")");
  }
  for (size_t i = 0; i < n; ++i) {
    if (reason == "time_jump") ++stats_.dropped_time_jump;
    drop(*c.held[i], reason);
  }
  c.held.erase(c.held.begin(), c.held.begin() + static_cast<std::ptrdiff_t>(n));
}

bool OrderedSource::checkTime(std::shared_ptr<Measurement>& m) {
  StreamClock& c = clocks_[m->sensor];
  const sod_time_ns t = m->t;
  if (plausible(c, t)) {
    // A plausible sample after held ones proves them outliers of this stream.
    dropHeld(c, c.held.size(), "time_jump");
    c.newest = std::max(c.newest, t);
    input_clock_ = std::max(input_clock_, t);
    return true;
  }
  // Held samples form one run at a consistent time; a sample far from it starts a new run.
  if (!c.held.empty() && std::llabs(t - c.held.back()->t) > jump_ns_)
    dropHeld(c, c.held.size(), "time_jump");
  c.held.push_back(std::move(m));
  // Bounded memory while the other streams have not decided: clouds and images are large.
  const Measurement& h = *c.held.back();
  const size_t cap = h.kind == SOD_MEAS_POINT_CLOUD || h.kind == SOD_MEAS_IMAGE ? 8 : 256;
  if (c.held.size() > cap) dropHeld(c, c.held.size() - cap, "time_jump");
  tryReset();
  return false;
}

// A reset of the whole input: every active stream (newest stamp within J of the input clock)
// holds samples, and the newest held samples agree within J.
void OrderedSource::tryReset() {
  sod_time_ns lo = INT64_MAX, hi = INT64_MIN;
  size_t active = 0;
  for (const auto& [name, c] : clocks_) {
    if (c.newest == INT64_MIN || c.newest < addSat(input_clock_, -jump_ns_)) continue;
    if (c.held.empty()) return;
    ++active;
    lo = std::min(lo, c.held.back()->t);
    hi = std::max(hi, c.held.back()->t);
  }
  if (active == 0 || nsToSeconds(hi, lo) > jump_ns_ * 1e-9) return;
  ++stats_.time_resets;
  const bool forward = lo > input_clock_;
  const std::string jump = fmtSeconds(nsToSeconds(lo, input_clock_));
  if (!forward) {
    logEvent("input reset: every active stream (" + std::to_string(active) + ") jumped by " + jump +
             " s from t=" + std::to_string(input_clock_) +
             " ns: time went back, the input ends here");
    for (auto& [name, c] : clocks_) dropHeld(c, c.held.size(), "after_reset");
    input_done_ = true;
    flushStereo(true);
    return;
  }
  logEvent("input reset: every active stream (" + std::to_string(active) + ") jumped by " + jump +
           " s from t=" + std::to_string(input_clock_) + " ns: continuing at the new times");
  // Release the held samples that agree with the new clock, in time order (read order on ties).
  std::vector<std::shared_ptr<Measurement>> release;
  for (auto& [name, c] : clocks_) {
    size_t keep_from = 0;
    for (size_t i = 0; i < c.held.size(); ++i)
      if (c.held[i]->t < addSat(lo, -jump_ns_)) keep_from = i + 1;
    dropHeld(c, keep_from, "time_jump");
    // A stream with nothing at the new times restarts: its next sample is judged against the
    // new input clock.
    if (c.held.empty()) c.newest = INT64_MIN;
    for (auto& h : c.held) {
      c.newest = h->t;
      release.push_back(std::move(h));
    }
    c.held.clear();
  }
  std::stable_sort(release.begin(), release.end(),
                   [](const auto& a, const auto& b) { return a->t < b->t; });
  input_clock_ = hi;
  for (auto& r : release) admit(std::move(r));
}

void OrderedSource::accept(std::shared_ptr<Measurement> m) {
  const auto off = offsets_ns_.find(m->sensor);
  if (off != offsets_ns_.end()) m->t += off->second;
  ++stats_.streams[m->sensor].read;
  if (jump_ns_ > 0 && !checkTime(m)) return;
  admit(std::move(m));
}

void OrderedSource::admit(std::shared_ptr<Measurement> m) {
  if (m->kind == SOD_MEAS_IMAGE) {
    int side = -1;
    std::string left;
    if (cfg_.stereo_pairs.count(m->sensor)) {
      side = 0;
      left = m->sensor;
    } else if (right_to_left_.count(m->sensor)) {
      side = 1;
      left = right_to_left_.at(m->sensor);
    }
    if (side >= 0) {
      newest_in_ = std::max(newest_in_, m->t);
      auto& other = pending_[1 - side][left];
      for (auto it = other.begin(); it != other.end(); ++it) {
        if (std::llabs((*it)->t - m->t) <= kStereoTolerance) {
          std::shared_ptr<Measurement> l = side == 0 ? m : *it;
          std::shared_ptr<Measurement> r = side == 0 ? *it : m;
          other.erase(it);
          l->images.resize(1);
          l->images.push_back(std::move(r->images.at(0)));
          l->sensor = left;
          push(std::move(l));
          flushStereo(false);
          return;
        }
      }
      pending_[side][left].push_back(std::move(m));
      flushStereo(false);
      return;
    }
  }
  push(std::move(m));
}

bool OrderedSource::fill() {
  if (input_done_) return false;
  auto m = std::make_shared<Measurement>();
  if (!readRaw(*m)) {
    input_done_ = true;
    for (auto& [name, c] : clocks_) dropHeld(c, c.held.size(), "time_jump");
    flushStereo(true);
    return false;
  }
  accept(std::move(m));
  // Nothing later can fall inside the crop once the input is a window past its end.
  if (!input_done_ && crop_end_ != std::numeric_limits<sod_time_ns>::max() &&
      newest_in_ > crop_end_ && newest_in_ - crop_end_ > horizon_ns_ + 1000000000LL) {
    input_done_ = true;
    for (auto& [name, c] : clocks_) dropHeld(c, c.held.size(), "time_jump");
    flushStereo(true);
  }
  return true;
}

bool OrderedSource::next(Measurement& out) {
  // Deliver the oldest buffered measurement once nothing within the window can precede it.
  while (heap_.empty() || (!input_done_ && heap_.front().t + horizon_ns_ > newest_in_)) {
    if (!fill() && input_done_) break;
  }
  if (heap_.empty()) return false;
  std::pop_heap(heap_.begin(), heap_.end(), Later{});
  Entry e = std::move(heap_.back());
  heap_.pop_back();
  last_out_ = e.t;
  out = std::move(*e.m);
  ++stats_.delivered;
  ++stats_.streams[out.sensor].delivered;
  if (out.kind == SOD_MEAS_IMAGE && out.images.size() == 2) {
    const std::string right = rightOf(out.sensor);
    if (!right.empty()) ++stats_.streams[right].delivered;
  }
  return true;
}

void OrderedSource::stop() {
  for (const Entry& e : heap_) drop(*e.m, "stopped");
  heap_.clear();
  for (auto& [name, c] : clocks_) dropHeld(c, c.held.size(), "stopped");
  for (auto& side : pending_)
    for (auto& [left, list] : side) {
      for (const auto& m : list) drop(*m, "stopped");
      list.clear();
    }
  input_done_ = true;
}

double OrderedSource::progress() const {
  const sod_time_ns b = startTime(), e = endTime();
  if (input_done_ && heap_.empty()) return 1.0;
  if (last_out_ == INT64_MIN || e <= b) return 0.0;
  return std::clamp(static_cast<double>(last_out_ - b) / static_cast<double>(e - b), 0.0, 1.0);
}

}  // namespace superodom
