#include "core/io/source.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/io/euroc_source.h"
#include "core/io/rosbag_source.h"

namespace superodom {
namespace {
constexpr sod_time_ns kStereoTolerance = 1000000;  // 1 ms: the two shutters of one stereo frame
constexpr size_t kMaxEvents = 200;

sod_time_ns secondsToNs(double s) { return static_cast<sod_time_ns>(std::llround(s * 1e9)); }
}  // namespace

Source::~Source() = default;

std::unique_ptr<Source> makeSource(const SourceConfig& cfg,
                                   const std::map<std::string, double>& time_offset_s_by_sensor) {
  if (cfg.type == "rosbag") return makeRosbagSource(cfg, time_offset_s_by_sensor);
  if (cfg.type == "euroc") return makeEurocSource(cfg, time_offset_s_by_sensor);
  throw ConfigError("source.type: unknown source type '" + cfg.type +
                    "' (expected rosbag or euroc)");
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

void OrderedSource::push(std::shared_ptr<Measurement> m) {
  if (m->t < crop_begin_ || m->t > crop_end_) return;
  if (m->t < last_out_) {
    // Older than something already delivered: the reorder window was too small for it.
    ++stats_.dropped_out_of_order;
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

void OrderedSource::accept(std::shared_ptr<Measurement> m) {
  const auto off = offsets_ns_.find(m->sensor);
  if (off != offsets_ns_.end()) m->t += off->second;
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
    flushStereo(true);
    return false;
  }
  accept(std::move(m));
  // Nothing later can fall inside the crop once the input is a window past its end.
  if (crop_end_ != std::numeric_limits<sod_time_ns>::max() && newest_in_ > crop_end_ &&
      newest_in_ - crop_end_ > horizon_ns_ + 1000000000LL) {
    input_done_ = true;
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
  return true;
}

double OrderedSource::progress() const {
  const sod_time_ns b = startTime(), e = endTime();
  if (input_done_ && heap_.empty()) return 1.0;
  if (last_out_ == INT64_MIN || e <= b) return 0.0;
  return std::clamp(static_cast<double>(last_out_ - b) / static_cast<double>(e - b), 0.0, 1.0);
}

}  // namespace superodom
