#include "core/io/rosbag_source.h"

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <set>

#include "core/io/livox_ros1_msg.h"
#include "core/io/ros_message_convert.h"

namespace superodom {
namespace {

const std::string kImu = "sensor_msgs/Imu";
const std::string kCloud = "sensor_msgs/PointCloud2";
const std::string kImage = "sensor_msgs/Image";
const std::string kCompressedImage = "sensor_msgs/CompressedImage";
const std::string kFix = "sensor_msgs/NavSatFix";
const std::string kOdom = "nav_msgs/Odometry";
const std::string kTwist = "geometry_msgs/TwistStamped";
const std::string kPose = "geometry_msgs/PoseStamped";
const std::string kPoseCov = "geometry_msgs/PoseWithCovarianceStamped";
const std::string kTf = "tf2_msgs/TFMessage";
const std::string kTfOld = "tf/tfMessage";  // tf's message: same layout and MD5 as tf2's

// ------------------------------------------------------------------ structure validation
class BagWalker {
 public:
  explicit BagWalker(const std::string& path) : path_(path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) throw SourceError(path + ": cannot open bag file");
    size_ = static_cast<uint64_t>(in.tellg());
    in_ = std::move(in);
  }

  void run() {
    static const char kMagic[] = "#ROSBAG V2.0\n";
    std::string magic = readBytes(0, 13);
    if (magic != kMagic) {
      if (magic.rfind("#ROSBAG V", 0) == 0) fail(0, "unsupported bag version (need 2.0)");
      fail(0, "not a ROS1 bag (bad magic)");
    }
    uint64_t off = 13;
    uint64_t index_pos = 0;
    uint32_t conn_count = 0, chunk_count = 0;
    std::set<uint64_t> record_offsets, chunk_offsets;
    uint32_t conns_after_index = 0, chunk_infos = 0;
    // Inner record offsets of the last uncompressed chunk, for its index entries.
    std::set<uint32_t> chunk_inner;
    uint32_t chunk_size = 0;
    bool chunk_plain = false;
    bool first = true;
    while (off < size_) {
      Record r = readRecord(off, size_);
      record_offsets.insert(off);
      if (first) {
        if (r.op != 0x03) fail(off, "first record is not the bag header");
        index_pos = u64(r, "index_pos", off);
        conn_count = u32(r, "conn_count", off);
        chunk_count = u32(r, "chunk_count", off);
        if (index_pos == 0) {
          fail(off, "bag is not indexed (the recording was not closed; try `rosbag reindex`)");
        }
        if (index_pos > size_) {
          fail(off, "index position " + std::to_string(index_pos) +
                        " lies beyond the end of the "
                        "file (" +
                        std::to_string(size_) + " bytes): the bag is truncated");
        }
        first = false;
      } else if (r.op == 0x05) {
        chunk_offsets.insert(off);
        chunk_size = u32(r, "size", off);
        const std::string comp = field(r, "compression", off);
        chunk_plain = comp == "none";
        if (comp != "none" && comp != "lz4" && comp != "bz2") {
          fail(off, "unknown chunk compression '" + comp + "'");
        }
        chunk_inner.clear();
        if (chunk_plain) {
          if (chunk_size != r.data_len) {
            fail(off, "uncompressed chunk size " + std::to_string(chunk_size) +
                          " differs from its data length " + std::to_string(r.data_len));
          }
          uint64_t ioff = r.data_off;
          const uint64_t iend = r.data_off + r.data_len;
          while (ioff < iend) {
            Record ir = readRecord(ioff, iend);
            if (ir.op != 0x02 && ir.op != 0x07) {
              fail(ioff, "unexpected record op " + std::to_string(ir.op) + " inside a chunk");
            }
            chunk_inner.insert(static_cast<uint32_t>(ioff - r.data_off));
            ioff = ir.data_off + ir.data_len;
          }
        }
      } else if (r.op == 0x04) {
        if (chunk_offsets.empty()) fail(off, "index data before any chunk");
        const uint32_t count = u32(r, "count", off);
        if (static_cast<uint64_t>(count) * 12 != r.data_len) {
          fail(off, "index data length " + std::to_string(r.data_len) + " does not hold " +
                        std::to_string(count) + " entries");
        }
        const std::string entries = readBytes(r.data_off, r.data_len);
        for (uint32_t k = 0; k < count; ++k) {
          uint32_t sec, nsec, eoff;
          std::memcpy(&sec, entries.data() + 12 * k, 4);
          std::memcpy(&nsec, entries.data() + 12 * k + 4, 4);
          std::memcpy(&eoff, entries.data() + 12 * k + 8, 4);
          const bool ok = chunk_plain ? chunk_inner.count(eoff) > 0 : eoff < chunk_size;
          if (!ok || nsec >= 1000000000u) {
            fail(r.data_off + 12 * k,
                 "index entry " + std::to_string(k) + " points outside its chunk's records");
          }
        }
      } else if (r.op == 0x06) {
        const uint64_t pos = u64(r, "chunk_pos", off);
        if (!chunk_offsets.count(pos)) {
          fail(off, "chunk info points to byte " + std::to_string(pos) + ", which is no chunk");
        }
        ++chunk_infos;
      } else if (r.op == 0x07) {
        if (off >= index_pos) ++conns_after_index;
      } else if (r.op != 0x02) {
        fail(off, "unexpected record op " + std::to_string(r.op));
      }
      off = r.data_off + r.data_len;
    }
    if (first) fail(13, "no bag header record: the file is truncated");
    if (!record_offsets.count(index_pos)) {
      fail(index_pos, "the bag header's index position is not the start of a record");
    }
    if (conns_after_index != conn_count || chunk_infos != chunk_count) {
      fail(index_pos, "index holds " + std::to_string(conns_after_index) + " connections and " +
                          std::to_string(chunk_infos) + " chunk infos, the header announces " +
                          std::to_string(conn_count) + " and " + std::to_string(chunk_count) +
                          ": the bag is truncated or corrupt");
    }
  }

 private:
  struct Record {
    uint8_t op = 0;
    std::map<std::string, std::string> fields;
    uint64_t data_off = 0;
    uint32_t data_len = 0;
  };

  [[noreturn]] void fail(uint64_t at, const std::string& what) const {
    throw SourceError(path_ + ": corrupt bag at byte " + std::to_string(at) + ": " + what);
  }

  std::string readBytes(uint64_t at, uint64_t n) {
    if (at + n > size_) fail(at, "unexpected end of file (truncated bag)");
    std::string s(n, '\0');
    in_.seekg(static_cast<std::streamoff>(at));
    in_.read(s.data(), static_cast<std::streamsize>(n));
    if (!in_) fail(at, "read error");
    return s;
  }

  uint32_t readU32(uint64_t at, uint64_t limit) {
    if (at + 4 > limit) fail(at, "record length field runs past the end of its container");
    const std::string b = readBytes(at, 4);
    uint32_t v;
    std::memcpy(&v, b.data(), 4);
    return v;
  }

  Record readRecord(uint64_t off, uint64_t limit) {
    Record r;
    const uint32_t hlen = readU32(off, limit);
    if (off + 4 + hlen + 4 > limit)
      fail(off,
           "record header length " + std::to_string(hlen) + " runs past the end of its container");
    const std::string h = readBytes(off + 4, hlen);
    size_t p = 0;
    while (p < h.size()) {
      if (p + 4 > h.size()) fail(off + 4 + p, "truncated header field length");
      uint32_t flen;
      std::memcpy(&flen, h.data() + p, 4);
      p += 4;
      if (flen > h.size() - p) fail(off + 4 + p, "header field runs past its header");
      const std::string f = h.substr(p, flen);
      p += flen;
      const auto eq = f.find('=');
      if (eq == std::string::npos) fail(off + 4 + p - flen, "header field without '='");
      r.fields[f.substr(0, eq)] = f.substr(eq + 1);
    }
    const auto op = r.fields.find("op");
    if (op == r.fields.end() || op->second.size() != 1) fail(off, "record without an op field");
    r.op = static_cast<uint8_t>(op->second[0]);
    r.data_len = readU32(off + 4 + hlen, limit);
    r.data_off = off + 8 + hlen;
    if (r.data_off + r.data_len > limit) {
      fail(off, "record data length " + std::to_string(r.data_len) +
                    " runs past the end of its container (truncated bag?)");
    }
    return r;
  }

  const std::string& field(const Record& r, const char* name, uint64_t off) const {
    const auto it = r.fields.find(name);
    if (it == r.fields.end()) fail(off, std::string("record lacks field '") + name + "'");
    return it->second;
  }
  uint32_t u32(const Record& r, const char* name, uint64_t off) const {
    const std::string& v = field(r, name, off);
    if (v.size() != 4) fail(off, std::string("field '") + name + "' is not 4 bytes");
    uint32_t x;
    std::memcpy(&x, v.data(), 4);
    return x;
  }
  uint64_t u64(const Record& r, const char* name, uint64_t off) const {
    const std::string& v = field(r, name, off);
    if (v.size() != 8) fail(off, std::string("field '") + name + "' is not 8 bytes");
    uint64_t x;
    std::memcpy(&x, v.data(), 8);
    return x;
  }

  std::string path_;
  std::ifstream in_;
  uint64_t size_ = 0;
};

// ------------------------------------------------------------------ bag access helpers
void openBag(rosbag::Bag& bag, const std::string& path) {
  validateBagStructure(path);
  try {
    bag.open(path, rosbag::bagmode::Read);
  } catch (const std::exception& e) {
    throw SourceError(path + ": cannot open bag: " + e.what());
  }
}

std::string topicList(const std::vector<BagTopicInfo>& topics) {
  std::string s;
  for (const auto& t : topics) {
    if (!s.empty()) s += ", ";
    s += t.topic + " (" + t.datatype + ", " + std::to_string(t.messages) + " msgs)";
  }
  return s.empty() ? "none" : s;
}

std::vector<BagTopicInfo> topicsOf(const rosbag::Bag& bag) {
  std::map<std::string, BagTopicInfo> by_topic;
  rosbag::View all(bag);
  for (const rosbag::ConnectionInfo* c : all.getConnections()) {
    auto& info = by_topic[c->topic];
    info.topic = c->topic;
    info.datatype = c->datatype;
  }
  for (auto& [topic, info] : by_topic) {
    rosbag::View v(bag, rosbag::TopicQuery(topic));
    info.messages = v.size();
  }
  std::vector<BagTopicInfo> out;
  for (auto& [topic, info] : by_topic) out.push_back(info);
  return out;
}

// Checks that `topic` exists with `type`; throws with the list of what the bag has.
void requireTopic(const std::string& path, const std::vector<BagTopicInfo>& topics,
                  const std::string& topic, const std::string* type) {
  for (const auto& t : topics) {
    if (t.topic != topic) continue;
    if (type && t.datatype != *type) {
      throw SourceError(path + ": topic " + topic + " has type " + t.datatype + ", expected " +
                        *type);
    }
    return;
  }
  throw SourceError(path + ": topic " + topic + " is not in the bag; it has: " + topicList(topics));
}

using rosmsg::stampNs;

// The measurement kind convert() makes of a message type.
uint32_t kindOf(const std::string& type) {
  if (type == kImu) return SOD_MEAS_IMU;
  if (type == kCloud || livox_ros_driver::isCustomMsgType(type)) return SOD_MEAS_POINT_CLOUD;
  if (type == kImage || type == kCompressedImage) return SOD_MEAS_IMAGE;
  if (type == kFix) return SOD_MEAS_GNSS;
  if (type == kOdom || type == kTwist) return SOD_MEAS_WHEEL;
  return SOD_MEAS_GENERIC;
}

template <typename Msg>
boost::shared_ptr<Msg> decode(const rosbag::MessageInstance& m, const std::string& path,
                              uint64_t index) {
  try {
    boost::shared_ptr<Msg> msg = m.instantiate<Msg>();
    if (!msg) throw std::runtime_error("type mismatch (" + m.getDataType() + ")");
    return msg;
  } catch (const std::exception& e) {
    throw SourceError(path + ": message " + std::to_string(index) + " on " + m.getTopic() +
                      " cannot be decoded: " + e.what());
  }
}

// ------------------------------------------------------------------ the source
class RosbagSource : public OrderedSource {
 public:
  RosbagSource(const SourceConfig& cfg, const std::map<std::string, double>& offsets)
      : OrderedSource(cfg, offsets), path_(cfg.path) {
    if (cfg.topics.empty()) throw SourceError(path_ + ": source.topics maps no topic to a sensor");
    openBag(bag_, path_);
    try {
      const auto topics = topicsOf(bag_);
      std::vector<std::string> wanted;
      for (const auto& [topic, sensor] : cfg.topics) {
        requireTopic(path_, topics, topic, nullptr);
        topic_to_sensor_[topic] = sensor;
        wanted.push_back(topic);
        for (const auto& t : topics)
          if (t.topic == topic) kinds_[sensor] = {"topic " + topic, t.datatype, kindOf(t.datatype)};
      }
      for (const auto& [topic, sensor] : cfg.topics) {
        bool is_right = false;
        for (const auto& [l, r] : cfg.stereo_pairs) is_right |= (r == sensor);
        if (!is_right) sensors_.push_back(sensor);
      }
      rosbag::View span(bag_, rosbag::TopicQuery(wanted));
      if (span.size() == 0) throw SourceError(path_ + ": the mapped topics hold no messages");
      begin_ = stampNs(span.getBeginTime());
      end_ = stampNs(span.getEndTime());
      initCrop();
      // Restrict the bag-time range to the crop, with a margin for header/receive latency.
      const sod_time_ns margin = 2000000000LL;
      const sod_time_ns b = std::max<sod_time_ns>(
          begin_,
          begin_ + static_cast<sod_time_ns>(std::max(0.0, cfg.start_offset_s) * 1e9) - margin);
      ros::Time tb, te;
      tb.fromNSec(static_cast<uint64_t>(b));
      te = ros::TIME_MAX;
      if (cfg.duration_s > 0.0) {
        te.fromNSec(static_cast<uint64_t>(b + margin +
                                          static_cast<sod_time_ns>(cfg.duration_s * 1e9) + margin));
      }
      view_ = std::make_unique<rosbag::View>(bag_, rosbag::TopicQuery(wanted), tb, te);
      it_ = view_->begin();
    } catch (const SourceError&) {
      throw;
    } catch (const std::exception& e) {
      throw SourceError(path_ + ": cannot index bag: " + e.what());
    }
  }

  sod_time_ns startTime() const override { return begin_; }
  sod_time_ns endTime() const override { return end_; }
  std::vector<std::string> sensors() const override { return sensors_; }
  std::map<std::string, StreamKind> streamKinds() const override { return kinds_; }
  std::string typeNamesOf(uint32_t kinds) const override {
    std::string s;
    const auto add = [&](const std::string& t) { s += (s.empty() ? "" : " or ") + t; };
    if (kinds & SOD_MEAS_IMU) add(kImu);
    if (kinds & SOD_MEAS_POINT_CLOUD) add(kCloud + " or livox_ros_driver(2)/CustomMsg");
    if (kinds & SOD_MEAS_IMAGE) add(kImage + " or " + kCompressedImage);
    if (kinds & SOD_MEAS_WHEEL) add(kOdom + " or " + kTwist);
    if (kinds & SOD_MEAS_GNSS) add(kFix);
    if (kinds & SOD_MEAS_GENERIC) add("any other message type");
    return s.empty() ? "nothing" : s;
  }

 protected:
  bool readRaw(Measurement& out) override {
    while (true) {
      try {
        if (it_ == view_->end()) return false;
        const rosbag::MessageInstance& m = *it_;
        const uint64_t index = index_++;
        const bool ok = convert(m, index, out);
        ++it_;
        if (ok) return true;
      } catch (const SourceError&) {
        throw;
      } catch (const std::exception& e) {
        throw SourceError(path_ + ": reading message " + std::to_string(index_) +
                          " failed: " + e.what());
      }
    }
  }

 private:
  void malformed(const rosbag::MessageInstance& m, uint64_t index, const std::string& why) {
    countMalformed(topic_to_sensor_.at(m.getTopic()));
    logEvent(path_ + ": message " + std::to_string(index) + " on " + m.getTopic() + " (" +
             m.getDataType() + ") skipped: " + why);
  }

  bool convert(const rosbag::MessageInstance& m, uint64_t index, Measurement& out) {
    const std::string& type = m.getDataType();
    out = Measurement{};
    out.sensor = topic_to_sensor_.at(m.getTopic());
    std::string why;
    bool ok = true;
    if (type == kImu) {
      ok = rosmsg::fromImu(*decode<sensor_msgs::Imu>(m, path_, index), out, why);
    } else if (type == kCloud) {
      ok = rosmsg::fromPointCloud2(*decode<sensor_msgs::PointCloud2>(m, path_, index), out, why);
    } else if (type == kImage) {
      ok = rosmsg::fromImage(*decode<sensor_msgs::Image>(m, path_, index), out, why);
    } else if (type == kCompressedImage) {
      ok = rosmsg::fromCompressedImage(*decode<sensor_msgs::CompressedImage>(m, path_, index), out,
                                       why);
    } else if (type == kFix) {
      ok = rosmsg::fromNavSatFix(*decode<sensor_msgs::NavSatFix>(m, path_, index), out, why);
    } else if (type == kOdom) {
      ok = rosmsg::fromOdometry(*decode<nav_msgs::Odometry>(m, path_, index), out, why);
    } else if (type == kTwist) {
      ok =
          rosmsg::fromTwistStamped(*decode<geometry_msgs::TwistStamped>(m, path_, index), out, why);
    } else if (livox_ros_driver::isCustomMsgType(type)) {
      ok = fromLivoxCustomMsg(fromRos1(*decode<livox_ros_driver::CustomMsg>(m, path_, index)), out,
                              why);
    } else {
      out.kind = SOD_MEAS_GENERIC;
      out.t = stampNs(m.getTime());
      out.generic.type_name = type;
      out.generic.bytes.resize(m.size());
      ros::serialization::OStream s(out.generic.bytes.data(),
                                    static_cast<uint32_t>(out.generic.bytes.size()));
      m.write(s);
    }
    if (!ok) malformed(m, index, why);
    return ok;
  }

  std::string path_;
  rosbag::Bag bag_;
  std::unique_ptr<rosbag::View> view_;
  rosbag::View::iterator it_;
  std::map<std::string, std::string> topic_to_sensor_;
  std::map<std::string, StreamKind> kinds_;  // by sensor
  std::vector<std::string> sensors_;
  sod_time_ns begin_ = 0, end_ = 0;
  uint64_t index_ = 0;
};

// Iterates every message of one topic of the expected type.
template <typename Msg, typename Fn>
void forEachMessage(const std::string& path, const std::string& topic, const std::string& type,
                    Fn fn) {
  rosbag::Bag bag;
  openBag(bag, path);
  try {
    requireTopic(path, topicsOf(bag), topic, &type);
    rosbag::View view(bag, rosbag::TopicQuery(topic));
    uint64_t index = 0;
    for (const rosbag::MessageInstance& m : view) fn(*decode<Msg>(m, path, index++));
  } catch (const SourceError&) {
    throw;
  } catch (const std::exception& e) {
    throw SourceError(path + ": reading " + topic + " failed: " + e.what());
  }
}

}  // namespace

void validateBagStructure(const std::string& bag) {
  BagWalker w(bag);
  w.run();
}

std::vector<BagTopicInfo> listBagTopics(const std::string& path) {
  rosbag::Bag bag;
  openBag(bag, path);
  try {
    return topicsOf(bag);
  } catch (const std::exception& e) {
    throw SourceError(path + ": cannot list topics: " + e.what());
  }
}

std::unique_ptr<Source> makeRosbagSource(const SourceConfig& cfg,
                                         const std::map<std::string, double>& offsets_s) {
  return std::make_unique<RosbagSource>(cfg, offsets_s);
}

std::vector<StampedPose> readGroundTruth(const std::string& bag, const std::string& topic) {
  std::vector<StampedPose> out;
  forEachMessage<geometry_msgs::PoseStamped>(
      bag, topic, kPose, [&](const geometry_msgs::PoseStamped& msg) {
        StampedPose sp;
        sp.t = stampNs(msg.header.stamp);
        sp.p = {msg.pose.position.x, msg.pose.position.y, msg.pose.position.z};
        const auto& o = msg.pose.orientation;
        sp.q = Eigen::Quaterniond(o.w, o.x, o.y, o.z);
        const double n = sp.q.norm();
        if (n > 1e-9)
          sp.q.coeffs() /= n;
        else
          sp.q = Eigen::Quaterniond::Identity();
        out.push_back(sp);
      });
  return out;
}

namespace {

// The datatype of `topic`; throws with the bag's topic list when it is absent.
std::string topicType(const std::string& path, const std::string& topic) {
  const auto topics = listBagTopics(path);
  for (const auto& t : topics) {
    if (t.topic == topic) return t.datatype;
  }
  requireTopic(path, topics, topic, nullptr);  // throws
  return {};
}

}  // namespace

std::vector<StampedPose> readPoseTrajectory(const std::string& path, const std::string& topic) {
  const std::string type = topicType(path, topic);
  std::vector<StampedPose> out;
  uint64_t index = 0;
  auto add = [&](bool ok, const StampedPose& sp, const std::string& why) {
    if (!ok) {
      throw SourceError(path + ": message " + std::to_string(index) + " on " + topic +
                        " is not a usable pose: " + why);
    }
    out.push_back(sp);
    ++index;
  };
  StampedPose sp;
  std::string why;
  if (type == kPose) {
    forEachMessage<geometry_msgs::PoseStamped>(path, topic, type, [&](const auto& m) {
      add(rosmsg::fromPoseStamped(m, sp, why), sp, why);
    });
  } else if (type == kPoseCov) {
    forEachMessage<geometry_msgs::PoseWithCovarianceStamped>(path, topic, type, [&](const auto& m) {
      add(rosmsg::fromPoseWithCovarianceStamped(m, sp, why), sp, why);
    });
  } else if (type == kOdom) {
    forEachMessage<nav_msgs::Odometry>(path, topic, type, [&](const auto& m) {
      add(rosmsg::fromOdometryPose(m, sp, why), sp, why);
    });
  } else {
    throw SourceError(path + ": topic " + topic + " has type " + type + "; a trajectory needs " +
                      kPose + ", " + kPoseCov + " or " + kOdom +
                      " (or a TF chain, TOPIC:PARENT.CHILD)");
  }
  return out;
}

std::vector<StampedTransform> readTransforms(const std::string& path, const std::string& topic) {
  const std::string type = topicType(path, topic);
  if (type != kTf && type != kTfOld) {
    throw SourceError(path + ": topic " + topic + " has type " + type + ", expected " + kTf);
  }
  std::vector<StampedTransform> out;
  uint64_t index = 0;
  std::string why;
  forEachMessage<tf2_msgs::TFMessage>(path, topic, type, [&](const tf2_msgs::TFMessage& m) {
    if (!rosmsg::fromTfMessage(m, out, why)) {
      throw SourceError(path + ": message " + std::to_string(index) + " on " + topic +
                        " is not usable: " + why);
    }
    ++index;
  });
  return out;
}

std::vector<StampedGnssFix> readNavSatFixes(const std::string& bag, const std::string& topic) {
  std::vector<StampedGnssFix> out;
  forEachMessage<sensor_msgs::NavSatFix>(bag, topic, kFix, [&](const sensor_msgs::NavSatFix& msg) {
    Measurement m;
    std::string why;
    rosmsg::fromNavSatFix(msg, m, why);  // the source's own conversion; it cannot fail
    out.push_back({m.t, m.gnss});
  });
  return out;
}

}  // namespace superodom
