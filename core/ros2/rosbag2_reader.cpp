#include "core/ros2/rosbag2_reader.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "core/ros2/compression.h"
#include "core/ros2/db3.h"
#include "core/ros2/mcap.h"
#include "core/ros2/ros2_messages.h"

namespace superodom::ros2 {
namespace {

namespace fs = std::filesystem;

enum class Storage { kUnknown, kMcap, kSqlite };

Storage storageOf(const uint8_t* head, size_t n) {
  static const uint8_t kMcap[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
  if (n >= 5 && std::memcmp(head, kMcap, 5) == 0) return Storage::kMcap;
  if (n >= 16 && std::memcmp(head, "SQLite format 3", 16) == 0) return Storage::kSqlite;
  return Storage::kUnknown;
}

Storage storageOfFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char head[16] = {};
  in.read(head, sizeof(head));
  return storageOf(reinterpret_cast<const uint8_t*>(head), static_cast<size_t>(in.gcount()));
}

const char* storageName(Storage s) {
  return s == Storage::kMcap ? "mcap" : s == Storage::kSqlite ? "sqlite3" : "unknown";
}

// The whole of a zstd-compressed split (compression_mode FILE), in memory.
std::vector<uint8_t> readZstdFile(const std::string& path) {
  auto src = openFileSource(path);
  std::vector<uint8_t> raw(static_cast<size_t>(src->size()));
  src->read(0, raw.size(), raw.data());
  Decompressor d;
  try {
    return d.decompressZstd(raw.data(), raw.size(), size_t{1} << 40);
  } catch (const CompressionError& e) {
    throw BagFormatError(path + ": cannot decompress the zstd-compressed split: " + e.what());
  }
}

struct MetaTopic {
  std::string name, type, serialization_format;
  uint64_t messages = 0;
};

}  // namespace

bool isRos2Bag(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return fs::is_regular_file(fs::path(path) / "metadata.yaml", ec);
  if (!fs::is_regular_file(path, ec)) return false;
  return storageOfFile(path) != Storage::kUnknown;
}

struct Rosbag2Reader::Impl {
  std::string path, metadata_path;
  bool has_metadata = false;
  std::string compression_mode, compression_format;
  std::vector<std::string> files;
  struct Split {
    std::string file;
    std::unique_ptr<StorageReader> reader;
    std::vector<size_t> to_merged;  // split topic index -> merged index
  };
  std::vector<Split> splits;
  std::vector<StorageTopic> topics;
  std::vector<std::string> notes;
  std::vector<MetaTopic> meta_topics;

  // Iteration.
  std::vector<size_t> sel_topics;
  int64_t begin = INT64_MIN, end = INT64_MAX;
  size_t split = 0;
  bool split_selected = false;
  uint64_t last_position = 0;
  size_t last_split = 0;
  Decompressor dec;
  std::vector<uint8_t> message;  // a decompressed message (compression_mode MESSAGE)

  [[noreturn]] void metaFail(const std::string& what) const {
    throw BagFormatError(metadata_path + ": " + what);
  }

  void readMetadata() {
    YAML::Node root;
    try {
      root = YAML::LoadFile(metadata_path);
    } catch (const YAML::Exception& e) {
      metaFail(std::string("cannot parse: ") + e.what());
    }
    try {
      const YAML::Node info = root["rosbag2_bagfile_information"];
      if (!info || !info.IsMap()) metaFail("no 'rosbag2_bagfile_information' map");
      const YAML::Node paths = info["relative_file_paths"];
      if (!paths || !paths.IsSequence() || paths.size() == 0) {
        metaFail("'relative_file_paths' names no split file");
      }
      if (info["compression_mode"]) compression_mode = info["compression_mode"].as<std::string>();
      if (info["compression_format"]) {
        compression_format = info["compression_format"].as<std::string>();
      }
      for (auto& c : compression_mode) c = static_cast<char>(std::toupper(c));
      if (!compression_mode.empty() && compression_mode != "NONE") {
        if (compression_format != "zstd") {
          metaFail("compression_format '" + compression_format + "' (mode " + compression_mode +
                   ") is not supported (zstd)");
        }
        if (compression_mode != "FILE" && compression_mode != "MESSAGE") {
          metaFail("compression_mode '" + compression_mode + "' is not FILE, MESSAGE or none");
        }
      }
      const std::string storage_id =
          info["storage_identifier"] ? info["storage_identifier"].as<std::string>() : "";
      const fs::path dir = fs::path(path);
      for (size_t k = 0; k < paths.size(); ++k) {
        const std::string rel = paths[k].as<std::string>();
        const fs::path p = dir / rel;
        std::error_code ec;
        if (!fs::is_regular_file(p, ec)) {
          metaFail("split '" + rel + "' (relative_file_paths[" + std::to_string(k) +
                   "]) does not exist in " + path);
        }
        files.push_back(p.string());
      }
      if (const YAML::Node tl = info["topics_with_message_count"]) {
        for (const YAML::Node& t : tl) {
          const YAML::Node md = t["topic_metadata"];
          if (!md) continue;
          MetaTopic m;
          m.name = md["name"] ? md["name"].as<std::string>() : "";
          m.type = md["type"] ? md["type"].as<std::string>() : "";
          m.serialization_format =
              md["serialization_format"] ? md["serialization_format"].as<std::string>() : "";
          m.messages = t["message_count"] ? t["message_count"].as<uint64_t>() : 0;
          meta_topics.push_back(m);
        }
      }
      storage_identifier = storage_id;
    } catch (const YAML::Exception& e) {
      metaFail(std::string("unexpected content: ") + e.what());
    }
  }
  std::string storage_identifier;

  void openSplit(const std::string& file) {
    Split s;
    s.file = file;
    const bool file_compressed = compression_mode == "FILE";
    std::vector<uint8_t> bytes;
    Storage kind;
    if (file_compressed) {
      bytes = readZstdFile(file);
      kind = storageOf(bytes.data(), bytes.size());
    } else {
      kind = storageOfFile(file);
    }
    if (kind == Storage::kUnknown) {
      throw BagFormatError(file + ": neither an MCAP file nor an SQLite database (" +
                           (file_compressed ? "after zstd decompression, " : "") +
                           "unknown magic)");
    }
    if (has_metadata && !storage_identifier.empty() && storage_identifier != storageName(kind)) {
      metaFail("storage_identifier is '" + storage_identifier + "' but split " + file + " is " +
               storageName(kind));
    }
    if (kind == Storage::kMcap) {
      s.reader =
          file_compressed ? McapReader::fromBuffer(std::move(bytes), file) : McapReader::open(file);
    } else {
      s.reader =
          file_compressed ? Db3Reader::fromBuffer(bytes, file) : std::make_unique<Db3Reader>(file);
    }
    for (const StorageTopic& t : s.reader->topics()) {
      size_t idx = topics.size();
      for (size_t k = 0; k < topics.size(); ++k) {
        if (topics[k].name == t.name) idx = k;
      }
      if (idx == topics.size()) {
        StorageTopic m = t;
        if (has_metadata && !m.type_origin.empty()) {
          m.type_origin += " of " + fs::path(file).filename().string();
        }
        m.messages = 0;
        m.first_log_time = m.last_log_time = kNoTime;
        topics.push_back(m);
      } else if (topics[idx].type != t.type) {
        throw BagFormatError(file + ": topic " + t.name + " has type '" + t.type +
                             "', an earlier split gives it '" + topics[idx].type + "'");
      }
      StorageTopic& m = topics[idx];
      if (t.messages > 0) {
        m.first_log_time =
            m.messages == 0 ? t.first_log_time : std::min(m.first_log_time, t.first_log_time);
        m.last_log_time =
            m.messages == 0 ? t.last_log_time : std::max(m.last_log_time, t.last_log_time);
        m.messages += t.messages;
      }
      s.to_merged.push_back(idx);
    }
    splits.push_back(std::move(s));
  }

  void checkAgainstMetadata() {
    for (const MetaTopic& mt : meta_topics) {
      const StorageTopic* t = nullptr;
      for (const auto& x : topics) {
        if (x.name == mt.name) t = &x;
      }
      if (!t) {
        if (mt.messages > 0) {
          notes.push_back(metadata_path + ": topic " + mt.name + " (" +
                          std::to_string(mt.messages) + " messages) is in no split");
        }
        continue;
      }
      if (!mt.type.empty() && mt.type != t->type) {
        metaFail("topic " + mt.name + " has type '" + mt.type + "' here and '" + t->type +
                 "' in its split");
      }
      if (mt.messages != t->messages) {
        notes.push_back(metadata_path + ": topic " + mt.name + " counts " +
                        std::to_string(mt.messages) + " messages, its splits hold " +
                        std::to_string(t->messages));
      }
    }
  }
};

std::string checkTopicType(const StorageTopic& t) {
  const std::string bad = checkTypeName(t.type);
  if (bad.empty()) return "";
  return "type " + bad + (t.type_origin.empty() ? "" : "; read from " + t.type_origin);
}

Rosbag2Reader::Rosbag2Reader(const std::string& path) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.path = path;
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    m.metadata_path = (fs::path(path) / "metadata.yaml").string();
    if (!fs::is_regular_file(m.metadata_path, ec)) {
      throw BagFormatError(path +
                           ": a directory without metadata.yaml is not a rosbag2 bag "
                           "(`ros2 bag reindex` writes one)");
    }
    m.has_metadata = true;
    m.readMetadata();
  } else if (fs::exists(path, ec)) {
    m.files.push_back(path);
  } else {
    throw BagFormatError(path + ": no such file or directory");
  }
  for (const auto& f : m.files) m.openSplit(f);
  if (m.has_metadata) m.checkAgainstMetadata();
  select({}, INT64_MIN, INT64_MAX);
}

Rosbag2Reader::~Rosbag2Reader() = default;

const std::string& Rosbag2Reader::path() const { return impl_->path; }
bool Rosbag2Reader::hasMetadata() const { return impl_->has_metadata; }
const std::vector<std::string>& Rosbag2Reader::files() const { return impl_->files; }
const std::vector<StorageTopic>& Rosbag2Reader::topics() const { return impl_->topics; }
const std::vector<std::string>& Rosbag2Reader::notes() const { return impl_->notes; }

int Rosbag2Reader::topicIndex(const std::string& name) const {
  for (size_t k = 0; k < impl_->topics.size(); ++k) {
    if (impl_->topics[k].name == name) return static_cast<int>(k);
  }
  return -1;
}

void Rosbag2Reader::select(const std::vector<size_t>& topics, int64_t begin, int64_t end) {
  impl_->sel_topics = topics;
  impl_->begin = begin;
  impl_->end = end;
  impl_->split = 0;
  impl_->split_selected = false;
}

bool Rosbag2Reader::next(StorageMessage& out) {
  Impl& m = *impl_;
  while (m.split < m.splits.size()) {
    Impl::Split& s = m.splits[m.split];
    if (!m.split_selected) {
      std::vector<size_t> local;
      bool any = m.sel_topics.empty();
      for (size_t k = 0; k < s.to_merged.size(); ++k) {
        if (std::find(m.sel_topics.begin(), m.sel_topics.end(), s.to_merged[k]) !=
            m.sel_topics.end()) {
          local.push_back(k);
          any = true;
        }
      }
      if (!any) {
        ++m.split;
        continue;
      }
      s.reader->select(local, m.begin, m.end);
      m.split_selected = true;
    }
    if (!s.reader->next(out)) {
      ++m.split;
      m.split_selected = false;
      continue;
    }
    out.topic = s.to_merged[out.topic];
    m.last_position = out.position;
    m.last_split = m.split;
    if (m.compression_mode == "MESSAGE") {
      try {
        m.message = m.dec.decompressZstd(out.data, out.size, size_t{1} << 32);
      } catch (const CompressionError& e) {
        throw BagFormatError(lastPosition() + ": cannot decompress the zstd message: " + e.what());
      }
      out.data = m.message.data();
      out.size = m.message.size();
    }
    return true;
  }
  return false;
}

std::string Rosbag2Reader::lastPosition() const {
  const Impl& m = *impl_;
  if (m.splits.empty()) return m.path;
  const Impl::Split& s = m.splits[std::min(m.last_split, m.splits.size() - 1)];
  const bool mcap = dynamic_cast<const McapReader*>(s.reader.get()) != nullptr;
  return s.file + (mcap ? ", byte " : ", row ") + std::to_string(m.last_position);
}

}  // namespace superodom::ros2
