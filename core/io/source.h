// Data sources: a time-ordered stream of Measurements from a recording (ROS 1 bag, ROS 2 bag,
// EuRoC folder).
// Every source applies the per-sensor time offsets of the deployment (t_host = t_sensor +
// offset), restores non-decreasing host time with a bounded reorder buffer, merges stereo pairs
// and crops to [start_offset_s, start_offset_s + duration_s] after startTime() (no lower bound
// when start_offset_s is 0, so stamps slightly before the file's first record time survive).
// The reorder buffer holds a measurement until the newest input is reorder_window_s plus the
// spread of the configured offsets (max - min, a known shift between streams) past it; anything
// arriving later than that behind the delivered stream is dropped and counted.
//
// Time sanity (source.max_time_jump_s = J, 0 = off), before reordering: the input clock is the
// newest stamp that passed this check on any stream. A sample stamped more than J ahead of it,
// or more than J behind its own stream's newest stamp, is held back rather than let move the
// clock. A later plausible sample of the same stream proves it an outlier: it is dropped and
// counted ("time_jump"). When every active stream (one that delivered within J of the input
// clock) has jumped to a mutually consistent time, the whole input was reset: the event is
// logged and counted; after a forward reset the held samples and the rest of the input are
// delivered at the new times, after a backward reset the input ends there (the estimator cannot
// go back in time) and the held samples are dropped ("after_reset"). The first sample of the
// input defines the clock.
#pragma once

#include <superodom/plugin_abi.h>

#include <cstdint>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config/deployment.h"
#include "core/io/measurement.h"

namespace superodom {

// Thrown for unreadable input; what() says where: file, line or message index and topic, and
// the byte offset for a corrupt bag.
class SourceError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What became of one stream's messages: read = delivered + sum(dropped), where a stereo right
// view merged into its left counts as delivered on both streams. Reasons: "malformed",
// "outside_crop", "out_of_order", "time_jump", "unpaired_stereo", "after_reset", "stopped" (held
// in the source's buffers when the caller stopped reading, stop()). `read` counts what the
// reader looked at: a source cropped or reset does not read its file to the end.
struct StreamStats {
  uint64_t read = 0;       // messages of this stream the reader handed over (or skipped)
  uint64_t delivered = 0;  // returned by next()
  std::map<std::string, uint64_t> dropped;  // by reason
  uint64_t droppedTotal() const;
};

struct SourceStats {
  uint64_t delivered = 0;             // measurements returned by next()
  uint64_t reordered = 0;             // arrived late but within the reorder window: re-sorted
  uint64_t dropped_out_of_order = 0;  // arrived later than the reorder window allows: dropped
  uint64_t malformed = 0;             // unusable messages skipped (each also logged in events)
  uint64_t unpaired_stereo = 0;       // stereo images without a partner within 1 ms: dropped
  // Stamped more than source.max_time_jump_s away from the input's clock (ahead of every
  // stream, or behind its own stream) and not confirmed by the other streams: dropped.
  uint64_t dropped_time_jump = 0;
  uint64_t time_resets = 0;  // jumps of the whole input (every active stream) by that much
  std::map<std::string, StreamStats> streams;  // by sensor name
  std::vector<std::string> events;  // human-readable log of recoverable problems (capped)
};

// What one stream of the recording carries: where it comes from ("topic /imu/data"), the
// recording's own type name ("sensor_msgs/Imu") and the measurement kind its messages become.
struct StreamKind {
  std::string origin;
  std::string type_name;
  uint32_t kind = 0;  // one sod_measurement_kind
};

class Source {
 public:
  virtual ~Source();
  // Fills `out` with the next measurement in non-decreasing host time; false at the end.
  // Throws SourceError for unrecoverable input problems.
  virtual bool next(Measurement& out) = 0;
  // Share of the input time span already delivered, 0..1.
  virtual double progress() const = 0;
  // Host-clock span of the input [ns] (before cropping).
  virtual sod_time_ns startTime() const = 0;
  virtual sod_time_ns endTime() const = 0;
  // Sensor names this source produces (stereo right cameras are merged into the left).
  virtual std::vector<std::string> sensors() const = 0;
  virtual const SourceStats& stats() const { return stats_; }
  // By sensor name (stereo right cameras included): what each stream carries, known before the
  // first next(). Empty when the source cannot tell; then nothing is checked.
  virtual std::map<std::string, StreamKind> streamKinds() const { return {}; }
  // The source's type names for a mask of measurement kinds, for messages ("nav_msgs/Odometry
  // or geometry_msgs/TwistStamped").
  virtual std::string typeNamesOf(uint32_t kinds) const;
  // The caller stops reading before the end (an interrupted run): whatever the source still
  // buffers is counted as dropped ("stopped"). next() returns false afterwards.
  virtual void stop() {}

 protected:
  SourceStats stats_;
};

// cfg.type "rosbag", "rosbag2" (core/ros2/rosbag2_source.h) or "euroc". time_offset_s_by_sensor:
// sensor name -> offset [s] (missing names have 0). Throws SourceError (bad path, missing
// topic/folder, corrupt file) or ConfigError (unknown type).
std::unique_ptr<Source> makeSource(const SourceConfig& cfg,
                                   const std::map<std::string, double>& time_offset_s_by_sensor);

// Implementation helper shared by the concrete sources: a reader hands over measurements in
// file order (host clock not yet applied) through readRaw(); this class applies offsets, merges
// stereo pairs, crops, and reorders.
class OrderedSource : public Source {
 public:
  bool next(Measurement& out) override;
  double progress() const override;
  void stop() override;

 protected:
  OrderedSource(const SourceConfig& cfg, const std::map<std::string, double>& offsets_s);
  // Next measurement in file order with `sensor` and `t` (sensor clock) set; false at the end.
  virtual bool readRaw(Measurement& out) = 0;
  // Must be called by the derived constructor once startTime() is known.
  void initCrop();
  void logEvent(const std::string& what);
  // A message of `sensor` the reader skipped as unusable (counted as read and dropped).
  void countMalformed(const std::string& sensor);
  // A message of `sensor` the reader skipped unread for `reason` (e.g. "outside_crop").
  void countSkipped(const std::string& sensor, const std::string& reason);
  std::string rightOf(const std::string& left) const;  // "" if not a stereo left
  // Host-time crop bounds (valid after initCrop()), so readers can skip expensive decoding.
  sod_time_ns cropBegin() const { return crop_begin_; }
  sod_time_ns cropEnd() const { return crop_end_; }

 private:
  struct Entry {
    sod_time_ns t;
    uint64_t seq;
    std::shared_ptr<Measurement> m;
  };
  struct Later {
    bool operator()(const Entry& a, const Entry& b) const {
      return a.t != b.t ? a.t > b.t : a.seq > b.seq;
    }
  };
  // Per-stream state of the time sanity check.
  struct StreamClock {
    sod_time_ns newest = INT64_MIN;  // newest stamp of this stream that passed the check
    std::vector<std::shared_ptr<Measurement>> held;  // implausible, awaiting a decision
  };
  void accept(std::shared_ptr<Measurement> m);
  void admit(std::shared_ptr<Measurement> m);  // offsets applied and stamp checked
  // False when m is held back (or dropped) by the time sanity check.
  bool checkTime(std::shared_ptr<Measurement>& m);
  bool plausible(const StreamClock& c, sod_time_ns t) const;
  void dropHeld(StreamClock& c, size_t n, const std::string& reason);
  void tryReset();
  void drop(const Measurement& m, const std::string& reason);
  void push(std::shared_ptr<Measurement> m);
  void flushStereo(bool all);
  bool fill();

  SourceConfig cfg_;
  std::map<std::string, sod_time_ns> offsets_ns_;
  std::map<std::string, std::string> right_to_left_;
  sod_time_ns window_ns_ = 0;   // configured reorder window
  sod_time_ns horizon_ns_ = 0;  // window + spread of the time offsets
  sod_time_ns crop_begin_ = 0, crop_end_ = 0;
  std::vector<Entry> heap_;
  uint64_t seq_ = 0;
  sod_time_ns newest_in_ = INT64_MIN;  // newest host time that entered the buffer
  sod_time_ns last_out_ = INT64_MIN;   // last host time delivered
  bool input_done_ = false;
  sod_time_ns jump_ns_ = 0;                    // source.max_time_jump_s; 0 = no check
  sod_time_ns input_clock_ = INT64_MIN;        // newest stamp that passed the check, any stream
  std::map<std::string, StreamClock> clocks_;  // by sensor name
  // Unmatched stereo halves, by left sensor name; 0 = left view, 1 = right view.
  std::map<std::string, std::vector<std::shared_ptr<Measurement>>> pending_[2];
};

}  // namespace superodom
