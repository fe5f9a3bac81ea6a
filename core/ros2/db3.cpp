#include "core/ros2/db3.h"

#include <sqlite3.h>
#include <sys/stat.h>

#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <set>

#include "core/io/rosbag_writer.h"

namespace superodom::ros2 {
namespace {

constexpr char kSqliteMagic[16] = "SQLite format 3";  // and its NUL: 16 bytes

// "file:" URI of a path, with the characters URIs reserve percent-encoded.
std::string fileUri(const std::string& path) {
  std::string u = "file:";
  for (unsigned char c : path) {
    if (c == '%' || c == '?' || c == '#' || c < 0x20 || c >= 0x7f) {
      char b[4];
      std::snprintf(b, sizeof(b), "%%%02X", c);
      u += b;
    } else {
      u += static_cast<char>(c);
    }
  }
  return u + "?immutable=1";
}

std::string text(sqlite3_stmt* s, int col) {
  const unsigned char* t = sqlite3_column_text(s, col);
  return t ? reinterpret_cast<const char*>(t) : "";
}

std::string join(const std::set<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s.empty() ? "none" : s;
}

}  // namespace

// ------------------------------------------------------------------ reader
Db3Reader::Db3Reader(const std::string& path) : name_(path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw BagFormatError(path + ": cannot open: " + std::strerror(errno));
  char head[16] = {};
  const size_t n = std::fread(head, 1, sizeof(head), f);
  std::fclose(f);
  if (n < sizeof(head) || std::memcmp(head, kSqliteMagic, 16) != 0) {
    throw BagFormatError(path +
                         ": not an SQLite 3 database (its first 16 bytes are not the "
                         "SQLite header)");
  }
  const int rc =
      sqlite3_open_v2(fileUri(path).c_str(), &db_, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr);
  if (rc != SQLITE_OK) fail("cannot open the database");
  load();
}

Db3Reader::Db3Reader(FromMemory, const std::vector<uint8_t>& bytes, const std::string& name)
    : name_(name), image_(bytes) {
  if (image_.size() < 16 || std::memcmp(image_.data(), kSqliteMagic, 16) != 0) {
    throw BagFormatError(name + ": not an SQLite 3 database (no SQLite header)");
  }
  if (sqlite3_open_v2(":memory:", &db_, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    fail("cannot open an in-memory database");
  }
  if (sqlite3_deserialize(db_, "main", image_.data(), static_cast<sqlite3_int64>(image_.size()),
                          static_cast<sqlite3_int64>(image_.size()),
                          SQLITE_DESERIALIZE_READONLY) != SQLITE_OK) {
    fail("cannot load the database image");
  }
  load();
}

std::unique_ptr<Db3Reader> Db3Reader::fromBuffer(const std::vector<uint8_t>& bytes,
                                                 const std::string& name) {
  return std::unique_ptr<Db3Reader>(new Db3Reader(FromMemory{}, bytes, name));
}

Db3Reader::~Db3Reader() {
  if (stmt_) sqlite3_finalize(stmt_);
  if (db_) sqlite3_close(db_);
}

void Db3Reader::fail(const std::string& what) const {
  const char* msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
  throw BagFormatError(name_ + ": " + what + " (sqlite3: " + msg + ")");
}

void Db3Reader::load() {
  // Runs `sql`, calling row(stmt) per row.
  auto query = [&](const std::string& sql, auto row) {
    sqlite3_stmt* raw = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &raw, nullptr) != SQLITE_OK) {
      fail("cannot query '" + sql + "'");
    }
    // Finalized however the rows end (row() may throw).
    std::unique_ptr<sqlite3_stmt, int (*)(sqlite3_stmt*)> s(raw, sqlite3_finalize);
    int rc;
    while ((rc = sqlite3_step(s.get())) == SQLITE_ROW) row(s.get());
    if (rc != SQLITE_DONE) fail("query '" + sql + "' failed");
  };
  std::set<std::string> tables;
  query("SELECT name FROM sqlite_master WHERE type='table'",
        [&](sqlite3_stmt* s) { tables.insert(text(s, 0)); });
  for (const char* t : {"topics", "messages"}) {
    if (!tables.count(t)) {
      throw BagFormatError(name_ + ": not a rosbag2 sqlite3 bag: it has no '" + t +
                           "' table (tables: " + join(tables) + ")");
    }
  }
  auto columns = [&](const std::string& table) {
    std::set<std::string> cols;
    query("PRAGMA table_info(" + table + ")", [&](sqlite3_stmt* s) { cols.insert(text(s, 1)); });
    return cols;
  };
  const std::set<std::string> tcols = columns("topics"), mcols = columns("messages");
  for (const char* c : {"id", "name", "type", "serialization_format"}) {
    if (!tcols.count(c)) {
      throw BagFormatError(name_ + ": the 'topics' table has no '" + c +
                           "' column (columns: " + join(tcols) + ")");
    }
  }
  for (const char* c : {"id", "topic_id", "timestamp", "data"}) {
    if (!mcols.count(c)) {
      throw BagFormatError(name_ + ": the 'messages' table has no '" + c +
                           "' column (columns: " + join(mcols) + ")");
    }
  }
  if (tables.count("schema")) {
    query("SELECT MAX(schema_version) FROM schema",
          [&](sqlite3_stmt* s) { schema_version_ = sqlite3_column_int(s, 0); });
  }
  const bool qos = tcols.count("offered_qos_profiles") > 0;
  std::map<int64_t, size_t> index_of;
  query(std::string("SELECT id, name, type, serialization_format") +
            (qos ? ", offered_qos_profiles" : "") + " FROM topics ORDER BY id",
        [&](sqlite3_stmt* s) {
          StorageTopic t;
          const int64_t id = sqlite3_column_int64(s, 0);
          t.name = text(s, 1);
          t.type = text(s, 2);
          t.type_origin = "the 'topics' row with id " + std::to_string(id);
          t.serialization_format = text(s, 3);
          if (qos) t.offered_qos_profiles = text(s, 4);
          for (const auto& o : topics_) {
            if (o.name == t.name) {
              throw BagFormatError(name_ + ": topic " + t.name + " is listed twice in 'topics'");
            }
          }
          index_of[id] = topics_.size();
          topic_ids_.push_back(id);
          topics_.push_back(t);
        });
  query("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id",
        [&](sqlite3_stmt* s) {
          const int64_t id = sqlite3_column_int64(s, 0);
          const auto it = index_of.find(id);
          if (it == index_of.end()) {
            throw BagFormatError(name_ + ": " + std::to_string(sqlite3_column_int64(s, 1)) +
                                 " messages have topic_id " + std::to_string(id) +
                                 ", which the 'topics' table does not list");
          }
          StorageTopic& t = topics_[it->second];
          t.messages = static_cast<uint64_t>(sqlite3_column_int64(s, 1));
          t.first_log_time = sqlite3_column_int64(s, 2);
          t.last_log_time = sqlite3_column_int64(s, 3);
        });
  select({}, INT64_MIN, INT64_MAX);
}

void Db3Reader::select(const std::vector<size_t>& topics, int64_t begin, int64_t end) {
  if (stmt_) sqlite3_finalize(stmt_);
  stmt_ = nullptr;
  std::string sql =
      "SELECT topic_id, timestamp, data, id FROM messages WHERE timestamp >= ?1 AND "
      "timestamp <= ?2";
  if (!topics.empty()) {
    sql += " AND topic_id IN (";
    for (size_t k = 0; k < topics.size(); ++k) {
      sql += (k ? "," : "") + std::to_string(topic_ids_.at(topics[k]));
    }
    sql += ")";
  }
  sql += " ORDER BY timestamp, id";
  if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt_, nullptr) != SQLITE_OK) {
    fail("cannot query the messages");
  }
  sqlite3_bind_int64(stmt_, 1, begin);
  sqlite3_bind_int64(stmt_, 2, end);
}

bool Db3Reader::next(StorageMessage& out) {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_DONE) return false;
  if (rc != SQLITE_ROW) fail("reading the messages failed");
  const int64_t id = sqlite3_column_int64(stmt_, 0);
  size_t idx = topic_ids_.size();
  // Topic ids are 1..N in practice: try the direct slot first.
  if (id >= 1 && static_cast<size_t>(id) <= topic_ids_.size() && topic_ids_[id - 1] == id) {
    idx = static_cast<size_t>(id - 1);
  } else {
    for (size_t k = 0; k < topic_ids_.size(); ++k) {
      if (topic_ids_[k] == id) idx = k;
    }
  }
  if (idx == topic_ids_.size()) {
    throw BagFormatError(name_ + ": message " + std::to_string(sqlite3_column_int64(stmt_, 3)) +
                         " has topic_id " + std::to_string(id) + ", which 'topics' does not list");
  }
  out.topic = idx;
  out.log_time = sqlite3_column_int64(stmt_, 1);
  out.data = static_cast<const uint8_t*>(sqlite3_column_blob(stmt_, 2));
  out.size = static_cast<size_t>(sqlite3_column_bytes(stmt_, 2));
  out.position = static_cast<uint64_t>(sqlite3_column_int64(stmt_, 3));
  return true;
}

// ------------------------------------------------------------------ writer
Db3Writer::Db3Writer(const std::string& path) : path_(path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0) throw BagWriteError(path + ": already exists");
  if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
      SQLITE_OK) {
    fail("cannot create the database");
  }
  // The file is written under a temporary name and renamed when complete: no journal needed.
  exec("PRAGMA journal_mode=OFF");
  exec("PRAGMA synchronous=OFF");
  exec(
      "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);"
      "INSERT INTO schema VALUES (3, 'humble');"
      "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
      "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
      "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
      "timestamp INTEGER NOT NULL, data BLOB NOT NULL);"
      "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
      "BEGIN");
  if (sqlite3_prepare_v2(db_, "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1,?2,?3)",
                         -1, &insert_, nullptr) != SQLITE_OK) {
    fail("cannot prepare the message insert");
  }
}

Db3Writer::~Db3Writer() {
  if (insert_) sqlite3_finalize(insert_);
  if (db_) sqlite3_close(db_);
}

void Db3Writer::fail(const std::string& what) const {
  throw BagWriteError(path_ + ": " + what +
                      " (sqlite3: " + (db_ ? sqlite3_errmsg(db_) : "out of memory") + ")");
}

void Db3Writer::exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string why = err ? err : "unknown error";
    sqlite3_free(err);
    throw BagWriteError(path_ + ": " + why);
  }
}

size_t Db3Writer::addTopic(const StorageTopic& topic, const std::string&) {
  if (!db_) throw BagWriteError(path_ + ": addTopic after close");
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(db_,
                         "INSERT INTO topics (id, name, type, serialization_format, "
                         "offered_qos_profiles) VALUES (?1,?2,?3,?4,?5)",
                         -1, &s, nullptr) != SQLITE_OK) {
    fail("cannot prepare the topic insert");
  }
  sqlite3_bind_int64(s, 1, static_cast<sqlite3_int64>(topics_ + 1));
  sqlite3_bind_text(s, 2, topic.name.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s, 3, topic.type.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s, 4, topic.serialization_format.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s, 5, topic.offered_qos_profiles.c_str(), -1, SQLITE_TRANSIENT);
  const int rc = sqlite3_step(s);
  sqlite3_finalize(s);
  if (rc != SQLITE_DONE) fail("cannot add topic " + topic.name);
  return topics_++;
}

void Db3Writer::write(size_t topic, int64_t log_time, const uint8_t* data, size_t size) {
  if (!db_) throw BagWriteError(path_ + ": write after close");
  if (topic >= topics_) throw BagWriteError(path_ + ": write to an unknown topic");
  sqlite3_bind_int64(insert_, 1, static_cast<sqlite3_int64>(topic + 1));
  sqlite3_bind_int64(insert_, 2, log_time);
  sqlite3_bind_blob64(insert_, 3, size ? data : reinterpret_cast<const uint8_t*>(""), size,
                      SQLITE_STATIC);
  const int rc = sqlite3_step(insert_);
  sqlite3_reset(insert_);
  sqlite3_clear_bindings(insert_);
  if (rc != SQLITE_DONE) fail("cannot write a message");
  bytes_ += size;
}

void Db3Writer::close() {
  if (!db_) return;
  exec("COMMIT");
  sqlite3_finalize(insert_);
  insert_ = nullptr;
  if (sqlite3_close(db_) != SQLITE_OK) fail("cannot close the database");
  db_ = nullptr;
}

}  // namespace superodom::ros2
