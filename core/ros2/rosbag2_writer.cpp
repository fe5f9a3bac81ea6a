#include "core/ros2/rosbag2_writer.h"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <filesystem>
#include <map>

#include "core/io/atomic_file.h"
#include "core/io/rosbag_writer.h"
#include "core/ros2/db3.h"
#include "core/ros2/mcap.h"

namespace superodom::ros2 {
namespace {

namespace fs = std::filesystem;

struct Split {
  std::string rel;
  int64_t first = 0, last = 0;
  uint64_t count = 0;
};

struct TopicInfo {
  std::string name;
  MsgKind kind;
  uint64_t count = 0;
};

}  // namespace

struct Rosbag2Writer::Impl {
  std::string path, temp;
  Rosbag2WriteOptions opt;
  std::unique_ptr<StorageWriter> storage;
  std::vector<TopicInfo> topics;
  std::map<std::string, size_t> topic_index;
  std::vector<int> in_split;  // topic -> index in the open split, -1 before its first message
  std::vector<Split> splits;
  bool closed = false;

  const char* ext() const { return opt.storage == "mcap" ? ".mcap" : ".db3"; }

  std::unique_ptr<StorageWriter> create(const std::string& file) {
    std::error_code ec;
    fs::remove(file, ec);
    if (opt.storage == "mcap") {
      McapWriterOptions m;
      m.compression = opt.compression;
      m.chunk_size = opt.chunk_size;
      return std::make_unique<McapWriter>(file, m);
    }
    return std::make_unique<Db3Writer>(file);
  }

  void openSplit() {
    Split s;
    s.rel = fs::path(path).filename().string() + "_" + std::to_string(splits.size()) + ext();
    storage = create((fs::path(temp) / s.rel).string());
    splits.push_back(s);
    std::fill(in_split.begin(), in_split.end(), -1);
  }

  void writeMetadata() {
    YAML::Emitter y;
    int64_t first = INT64_MAX, last = INT64_MIN;
    uint64_t total = 0;
    for (const auto& s : splits) {
      if (s.count == 0) continue;
      first = std::min(first, s.first);
      last = std::max(last, s.last);
      total += s.count;
    }
    if (total == 0) first = last = 0;
    auto time = [&](const char* key, const char* unit, int64_t v) {
      y << YAML::Key << key << YAML::Value << YAML::BeginMap << YAML::Key << unit << YAML::Value
        << v << YAML::EndMap;
    };
    y << YAML::BeginMap << YAML::Key << "rosbag2_bagfile_information" << YAML::Value
      << YAML::BeginMap;
    y << YAML::Key << "version" << YAML::Value << 5;
    y << YAML::Key << "storage_identifier" << YAML::Value << opt.storage;
    time("duration", "nanoseconds", last - first);
    time("starting_time", "nanoseconds_since_epoch", first);
    y << YAML::Key << "message_count" << YAML::Value << total;
    y << YAML::Key << "topics_with_message_count" << YAML::Value << YAML::BeginSeq;
    for (const auto& t : topics) {
      y << YAML::BeginMap << YAML::Key << "topic_metadata" << YAML::Value << YAML::BeginMap;
      y << YAML::Key << "name" << YAML::Value << t.name;
      y << YAML::Key << "type" << YAML::Value << ros2TypeName(t.kind);
      y << YAML::Key << "serialization_format" << YAML::Value << "cdr";
      y << YAML::Key << "offered_qos_profiles" << YAML::Value << "";
      y << YAML::EndMap << YAML::Key << "message_count" << YAML::Value << t.count << YAML::EndMap;
    }
    y << YAML::EndSeq;
    y << YAML::Key << "compression_format" << YAML::Value << "";
    y << YAML::Key << "compression_mode" << YAML::Value << "";
    y << YAML::Key << "relative_file_paths" << YAML::Value << YAML::BeginSeq;
    for (const auto& s : splits) y << s.rel;
    y << YAML::EndSeq;
    y << YAML::Key << "files" << YAML::Value << YAML::BeginSeq;
    for (const auto& s : splits) {
      y << YAML::BeginMap << YAML::Key << "path" << YAML::Value << s.rel;
      time("starting_time", "nanoseconds_since_epoch", s.count ? s.first : 0);
      time("duration", "nanoseconds", s.count ? s.last - s.first : 0);
      y << YAML::Key << "message_count" << YAML::Value << s.count << YAML::EndMap;
    }
    y << YAML::EndSeq << YAML::EndMap << YAML::EndMap;
    try {
      writeFileAtomically((fs::path(temp) / "metadata.yaml").string(),
                          std::string(y.c_str()) + "\n");
    } catch (const FileWriteError& e) {
      throw BagWriteError(e.what());
    }
  }

  void abandon() noexcept {
    storage.reset();
    std::error_code ec;
    if (!temp.empty()) fs::remove_all(temp, ec);
    if (!temp.empty()) unregisterTempFile(temp);
  }
};

Rosbag2Writer::Rosbag2Writer(const std::string& path, const Rosbag2WriteOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.path = path;
  m.opt = options;
  if (m.opt.storage != "mcap" && m.opt.storage != "sqlite3") {
    throw BagWriteError(path + ": unknown ROS 2 bag storage '" + m.opt.storage +
                        "' (mcap or sqlite3)");
  }
  if (m.opt.directory) {
    // The bag directory is built beside its final place and renamed into it by close().
    m.temp = atomicTempPath(path);
    std::error_code ec;
    fs::remove_all(m.temp, ec);
    removeDeadTempFiles(path);  // what a writer killed while writing `path` left
    registerTempDirectory(m.temp);  // removed if a signal ends the process
    if (!fs::create_directories(m.temp, ec) || ec) {
      unregisterTempFile(m.temp);
      throw BagWriteError(path + ": cannot create the bag directory " + m.temp + ": " +
                          ec.message());
    }
    try {
      m.openSplit();
    } catch (...) {
      m.abandon();
      throw;
    }
  } else {
    m.temp = atomicTempPath(path);
    removeDeadTempFiles(path);
    registerTempFile(m.temp);
    try {
      m.storage = m.create(m.temp);
    } catch (...) {
      m.abandon();
      throw;
    }
  }
}

Rosbag2Writer::~Rosbag2Writer() {
  if (!impl_->closed) impl_->abandon();
}

void Rosbag2Writer::writeSerialized(const std::string& topic, MsgKind kind, int64_t log_time,
                                    const std::vector<uint8_t>& cdr) {
  Impl& m = *impl_;
  if (m.closed) throw BagWriteError(m.path + ": write after close");
  if (log_time <= 0) {
    throw BagWriteError(m.path + ": ROS time must be > 0 ns, got " + std::to_string(log_time));
  }
  auto [it, fresh] = m.topic_index.emplace(topic, m.topics.size());
  if (fresh) {
    m.topics.push_back({topic, kind, 0});
    m.in_split.push_back(-1);
  } else if (m.topics[it->second].kind != kind) {
    throw BagWriteError(m.path + ": topic " + topic + " written as " + ros2TypeName(kind) +
                        " after " + ros2TypeName(m.topics[it->second].kind));
  }
  const size_t t = it->second;
  if (m.opt.directory && m.opt.split_duration_s > 0 && m.splits.back().count > 0 &&
      static_cast<double>(log_time - m.splits.back().first) * 1e-9 >= m.opt.split_duration_s) {
    m.storage->close();
    m.openSplit();
  }
  if (m.in_split[t] < 0) {
    StorageTopic st;
    st.name = topic;
    st.type = ros2TypeName(kind);
    st.serialization_format = "cdr";
    m.in_split[t] = static_cast<int>(m.storage->addTopic(st, messageDefinition(kind)));
  }
  m.storage->write(static_cast<size_t>(m.in_split[t]), log_time, cdr.data(), cdr.size());
  ++m.topics[t].count;
  if (m.opt.directory) {
    Split& s = m.splits.back();
    if (s.count == 0) s.first = log_time;
    s.first = std::min(s.first, log_time);
    s.last = std::max(s.last, log_time);
    ++s.count;
  }
}

void Rosbag2Writer::close() {
  Impl& m = *impl_;
  if (m.closed) return;
  try {
    m.storage->close();
    m.storage.reset();
    if (!m.opt.directory) {
      commitTempFile(m.temp, m.path);
    } else {
      m.writeMetadata();
      // A previous bag under the path is moved aside, the new one renamed in, the old removed.
      std::error_code ec;
      std::string old;
      if (fs::exists(m.path, ec)) {
        old = m.path + ".old." + std::to_string(static_cast<long>(::getpid()));
        fs::remove_all(old, ec);
        fs::rename(m.path, old, ec);
        if (ec) throw BagWriteError(m.path + ": cannot replace the existing bag: " + ec.message());
      }
      fs::rename(m.temp, m.path, ec);
      if (ec) throw BagWriteError(m.path + ": cannot move the bag into place: " + ec.message());
      unregisterTempFile(m.temp);
      if (!old.empty()) fs::remove_all(old, ec);
    }
  } catch (const FileWriteError& e) {
    m.abandon();
    throw BagWriteError(e.what());
  } catch (...) {
    m.abandon();
    throw;
  }
  m.closed = true;
}

}  // namespace superodom::ros2
