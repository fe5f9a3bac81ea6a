#include "core/ros2/rosbag2_source.h"

#include <algorithm>
#include <optional>

#include "core/io/livox_convert.h"
#include "core/io/ros_message_convert.h"
#include "core/ros2/ros2_messages.h"
#include "core/ros2/rosbag2_reader.h"

namespace superodom {
namespace {

using ros2::MsgKind;

std::string topicList(const std::vector<ros2::StorageTopic>& topics) {
  std::string s;
  for (const auto& t : topics) {
    if (!s.empty()) s += ", ";
    s += t.name + " (" + t.type + ", " + std::to_string(t.messages) + " msgs)";
  }
  return s.empty() ? "none" : s;
}

class Rosbag2Source : public OrderedSource {
 public:
  Rosbag2Source(const SourceConfig& cfg, const std::map<std::string, double>& offsets)
      : OrderedSource(cfg, offsets), path_(cfg.path) {
    if (cfg.topics.empty()) throw SourceError(path_ + ": source.topics maps no topic to a sensor");
    try {
      reader_ = std::make_unique<ros2::Rosbag2Reader>(path_);
    } catch (const ros2::BagFormatError& e) {
      throw SourceError(e.what());
    }
    for (const std::string& note : reader_->notes()) logEvent(note);
    const auto& topics = reader_->topics();
    kinds_.assign(topics.size(), MsgKind::kUnknown);
    sensor_of_.assign(topics.size(), "");
    std::vector<size_t> wanted;
    int64_t first = INT64_MAX, last = INT64_MIN;
    for (const auto& [topic, sensor] : cfg.topics) {
      const int idx = reader_->topicIndex(topic);
      if (idx < 0) {
        throw SourceError(path_ + ": topic " + topic +
                          " is not in the bag; it has: " + topicList(topics));
      }
      const ros2::StorageTopic& t = topics[idx];
      const std::string bad = ros2::checkTopicType(t);
      if (!bad.empty()) throw SourceError(path_ + ": topic " + topic + ": " + bad);
      if (t.serialization_format != "cdr") {
        throw SourceError(path_ + ": topic " + topic + " is serialized as '" +
                          t.serialization_format + "', not cdr");
      }
      kinds_[idx] = ros2::kindOfType(t.type);
      sensor_of_[idx] = sensor;
      wanted.push_back(static_cast<size_t>(idx));
      if (t.messages > 0) {
        first = std::min(first, t.first_log_time);
        last = std::max(last, t.last_log_time);
      }
    }
    for (const auto& [topic, sensor] : cfg.topics) {
      bool is_right = false;
      for (const auto& [l, r] : cfg.stereo_pairs) is_right |= (r == sensor);
      if (!is_right) sensors_.push_back(sensor);
    }
    if (first > last) throw SourceError(path_ + ": the mapped topics hold no messages");
    begin_ = first;
    end_ = last;
    initCrop();
    // The same log-time window as the ROS 1 source: the crop with a margin for the latency
    // between a header stamp and its receive time.
    const sod_time_ns margin = 2000000000LL;
    const sod_time_ns b = std::max<sod_time_ns>(
        begin_,
        begin_ + static_cast<sod_time_ns>(std::max(0.0, cfg.start_offset_s) * 1e9) - margin);
    sod_time_ns e = INT64_MAX;
    if (cfg.duration_s > 0.0) {
      e = b + margin + static_cast<sod_time_ns>(cfg.duration_s * 1e9) + margin;
    }
    reader_->select(wanted, b, e);
  }

  sod_time_ns startTime() const override { return begin_; }
  sod_time_ns endTime() const override { return end_; }
  std::vector<std::string> sensors() const override { return sensors_; }

  bool next(Measurement& out) override {
    if (OrderedSource::next(out)) return true;
    if (error_) {
      const std::string e = *error_;
      error_.reset();
      throw SourceError(e);
    }
    return false;
  }

 protected:
  bool readRaw(Measurement& out) override {
    if (error_) return false;
    ros2::StorageMessage m;
    while (true) {
      try {
        if (!reader_->next(m)) return false;
      } catch (const ros2::BagFormatError& e) {
        // Deliver what came before, then report (next()).
        error_ = e.what();
        return false;
      }
      const uint64_t index = index_++;
      if (convert(m, index, out)) return true;
    }
  }

 private:
  template <typename Msg>
  bool decodeInto(const ros2::StorageMessage& m, Msg& msg, std::string& why) {
    try {
      ros2::decode(m.data, m.size, msg);
      return true;
    } catch (const ros2::CdrError& e) {
      why = std::string("CDR does not decode: ") + e.what();
      return false;
    }
  }

  template <typename View>
  bool decodeViewInto(const ros2::StorageMessage& m, View& view, std::string& why) {
    try {
      ros2::decodeView(m.data, m.size, view);
      return true;
    } catch (const ros2::CdrError& e) {
      why = std::string("CDR does not decode: ") + e.what();
      return false;
    }
  }

  bool convert(const ros2::StorageMessage& m, uint64_t index, Measurement& out) {
    out = Measurement{};
    out.sensor = sensor_of_[m.topic];
    std::string why;
    bool ok = false;
    switch (kinds_[m.topic]) {
      case MsgKind::kImu: {
        sensor_msgs::Imu msg;
        ok = decodeInto(m, msg, why) && rosmsg::fromImu(msg, out, why);
        break;
      }
      case MsgKind::kPointCloud2: {
        PointCloud2View view;  // the points stay in the bag's buffer
        ok = decodeViewInto(m, view, why) && rosmsg::fromPointCloud2(view, out, why);
        break;
      }
      case MsgKind::kImage: {
        rosmsg::ImageView view;
        ok = decodeViewInto(m, view, why) && rosmsg::fromImage(view, out, why);
        break;
      }
      case MsgKind::kCompressedImage: {
        sensor_msgs::CompressedImage msg;
        ok = decodeInto(m, msg, why) && rosmsg::fromCompressedImage(msg, out, why);
        break;
      }
      case MsgKind::kNavSatFix: {
        sensor_msgs::NavSatFix msg;
        ok = decodeInto(m, msg, why) && rosmsg::fromNavSatFix(msg, out, why);
        break;
      }
      case MsgKind::kOdometry: {
        nav_msgs::Odometry msg;
        ok = decodeInto(m, msg, why) && rosmsg::fromOdometry(msg, out, why);
        break;
      }
      case MsgKind::kTwistStamped: {
        geometry_msgs::TwistStamped msg;
        ok = decodeInto(m, msg, why) && rosmsg::fromTwistStamped(msg, out, why);
        break;
      }
      case MsgKind::kLivoxCustomMsg: {
        LivoxCustomMsg msg;
        ok = decodeInto(m, msg, why) && fromLivoxCustomMsg(msg, out, why);
        break;
      }
      default: {
        // Any other type, as the ROS 1 source does: its serialized bytes at the receive time.
        out.kind = SOD_MEAS_GENERIC;
        out.t = m.log_time;
        out.generic.type_name = reader_->topics()[m.topic].type;
        out.generic.bytes.assign(m.data, m.data + m.size);
        ok = true;
        break;
      }
    }
    if (!ok) {
      const auto& t = reader_->topics()[m.topic];
      countMalformed(out.sensor.empty() ? sensor_of_[m.topic] : out.sensor);
      logEvent(reader_->lastPosition() + ": message " + std::to_string(index) + " on " + t.name +
               " (" + t.type + ") skipped: " + why);
    }
    return ok;
  }

  std::string path_;
  std::unique_ptr<ros2::Rosbag2Reader> reader_;
  std::vector<MsgKind> kinds_;
  std::vector<std::string> sensor_of_;
  std::vector<std::string> sensors_;
  sod_time_ns begin_ = 0, end_ = 0;
  uint64_t index_ = 0;
  std::optional<std::string> error_;
};

}  // namespace

std::unique_ptr<Source> makeRosbag2Source(const SourceConfig& cfg,
                                          const std::map<std::string, double>& offsets_s) {
  return std::make_unique<Rosbag2Source>(cfg, offsets_s);
}

}  // namespace superodom
