#include "point_cloud_io.h"

#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <cctype>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom {
namespace lidar {
// Header checks done before PCL sees a file: PCL's readers trust the header (a garbage PCD or
// `COUNT -1` crashes inside them, a binary_compressed PCD with a false size makes them allocate
// it) and PCL's PLY reader fills missing x/y/z with zeros. Each check names the file and line.
namespace {

// Hard limits on what the tool reads (documented in the tool's --help and docs/lidar_align.md).
constexpr uint64_t kMaxPoints = 50'000'000;
constexpr uint64_t kMaxDataBytes = 2ull << 30;  // 2 GiB of point data

[[noreturn]] void bad(const std::string& path, const std::string& why) {
  throw std::runtime_error("cannot read point cloud '" + path + "': " + why);
}

std::vector<std::string> words(const std::string& line) {
  std::istringstream is(line);
  std::vector<std::string> w;
  for (std::string s; is >> s;) w.push_back(s);
  return w;
}

bool parseCount(const std::string& s, uint64_t* v) {
  if (s.empty() || s.size() > 19) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  *v = std::stoull(s);
  return true;
}

// Reads header lines until `last_keyword` starts a line; returns the byte offset after it.
// Refuses a header that is not text or longer than 64 KiB.
std::vector<std::string> readHeader(const std::string& path, std::ifstream& in,
                                    const std::string& last_keyword, uint64_t* data_offset) {
  std::vector<std::string> lines;
  std::string line;
  uint64_t bytes = 0;
  while (std::getline(in, line)) {
    bytes += line.size() + 1;
    if (bytes > 65536) bad(path, "no end of header within 64 KiB (not a point cloud file?)");
    for (unsigned char c : line)
      if (c < 0x20 && c != '\t' && c != '\r')
        bad(path, "header line " + std::to_string(lines.size() + 1) + " is not text");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(line);
    const auto w = words(line);
    if (!w.empty() && w[0] == last_keyword) {
      *data_offset = bytes;
      return lines;
    }
  }
  bad(path, "header has no '" + last_keyword + "' line");
}

void checkPcd(const std::string& path, uint64_t file_size) {
  std::ifstream in(path, std::ios::binary);
  uint64_t data_offset = 0;
  const auto lines = readHeader(path, in, "DATA", &data_offset);
  std::map<std::string, std::vector<std::string>> key;
  for (size_t i = 0; i < lines.size(); ++i) {
    auto w = words(lines[i]);
    if (w.empty() || w[0][0] == '#') continue;
    const std::string k = w[0];
    static const std::set<std::string> known = {"VERSION",   "FIELDS", "COLUMNS", "SIZE",
                                                "TYPE",      "COUNT",  "WIDTH",   "HEIGHT",
                                                "VIEWPOINT", "POINTS", "DATA"};
    if (!known.count(k))
      bad(path, "header line " + std::to_string(i + 1) + ": unknown PCD keyword '" +
                    k.substr(0, 40) + "'");
    w.erase(w.begin());
    key[k == "COLUMNS" ? "FIELDS" : k] = w;
  }
  for (const char* k : {"FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "POINTS", "DATA"})
    if (!key.count(k)) bad(path, std::string("PCD header has no ") + k + " line");
  const auto& fields = key["FIELDS"];
  const size_t n = fields.size();
  if (n == 0 || n > 256) bad(path, "PCD FIELDS: expected 1..256 names, got " + std::to_string(n));
  std::vector<std::string> count =
      key.count("COUNT") ? key["COUNT"] : std::vector<std::string>(n, "1");
  if (key["SIZE"].size() != n || key["TYPE"].size() != n || count.size() != n)
    bad(path, "PCD SIZE, TYPE and COUNT must have one entry per field (" + std::to_string(n) +
                  " FIELDS)");
  uint64_t point_bytes = 0;
  std::map<std::string, std::string> xyz_type;
  for (size_t i = 0; i < n; ++i) {
    uint64_t size = 0, cnt = 0;
    if (!parseCount(key["SIZE"][i], &size) || (size != 1 && size != 2 && size != 4 && size != 8))
      bad(path, "PCD SIZE of field '" + fields[i] + "' must be 1, 2, 4 or 8, got '" +
                    key["SIZE"][i] + "'");
    const std::string& type = key["TYPE"][i];
    if (type != "F" && type != "I" && type != "U")
      bad(path, "PCD TYPE of field '" + fields[i] + "' must be F, I or U, got '" + type + "'");
    if (type == "F" && size != 4 && size != 8)
      bad(path, "PCD field '" + fields[i] + "': TYPE F needs SIZE 4 or 8");
    if (!parseCount(count[i], &cnt) || cnt < 1 || cnt > 4096)
      bad(path, "PCD COUNT of field '" + fields[i] + "' must be 1..4096, got '" + count[i] + "'");
    point_bytes += size * cnt;
    if (fields[i] == "x" || fields[i] == "y" || fields[i] == "z") xyz_type[fields[i]] = type;
  }
  for (const char* c : {"x", "y", "z"}) {
    if (!xyz_type.count(c)) bad(path, std::string("PCD has no '") + c + "' field");
    if (xyz_type[c] != "F") bad(path, std::string("PCD field '") + c + "' is not floating point");
  }
  uint64_t width = 0, height = 0, points = 0;
  if (key["WIDTH"].size() != 1 || !parseCount(key["WIDTH"][0], &width) ||
      key["HEIGHT"].size() != 1 || !parseCount(key["HEIGHT"][0], &height) ||
      key["POINTS"].size() != 1 || !parseCount(key["POINTS"][0], &points))
    bad(path, "PCD WIDTH, HEIGHT and POINTS must be non-negative integers");
  if (width == 0 || height == 0 || points == 0) bad(path, "PCD has no points");
  if (width > kMaxPoints || height > kMaxPoints || width * height != points)
    bad(path, "PCD POINTS (" + key["POINTS"][0] + ") is not WIDTH x HEIGHT (" + key["WIDTH"][0] +
                  " x " + key["HEIGHT"][0] + ")");
  if (points > kMaxPoints)
    bad(path, "PCD has " + std::to_string(points) + " points, more than this tool reads (" +
                  std::to_string(kMaxPoints) + ")");
  const uint64_t data_bytes = points * point_bytes;
  if (data_bytes > kMaxDataBytes)
    bad(path, "PCD point data would be " + std::to_string(data_bytes) + " bytes (limit " +
                  std::to_string(kMaxDataBytes) + ")");
  const auto& data = key["DATA"];
  const std::string mode = data.empty() ? "" : data[0];
  const uint64_t remaining = file_size >= data_offset ? file_size - data_offset : 0;
  if (mode == "ascii") {
    // At least one digit and one separator per value.
    if (remaining < 2 * points * n)
      bad(path, "PCD declares " + std::to_string(points) + " ascii points but has only " +
                    std::to_string(remaining) + " bytes of data (truncated?)");
  } else if (mode == "binary") {
    if (remaining < data_bytes)
      bad(path, "PCD binary data is " + std::to_string(remaining) + " bytes, the header needs " +
                    std::to_string(data_bytes) + " (truncated?)");
  } else if (mode == "binary_compressed") {
    in.clear();
    in.seekg(static_cast<std::streamoff>(data_offset));
    uint32_t sizes[2] = {0, 0};  // compressed, uncompressed [bytes], little-endian
    unsigned char b[8];
    if (!in.read(reinterpret_cast<char*>(b), 8))
      bad(path, "PCD binary_compressed data has no size words (truncated?)");
    for (int k = 0; k < 2; ++k)
      sizes[k] = uint32_t(b[4 * k]) | uint32_t(b[4 * k + 1]) << 8 | uint32_t(b[4 * k + 2]) << 16 |
                 uint32_t(b[4 * k + 3]) << 24;
    if (sizes[1] != data_bytes)
      bad(path, "PCD binary_compressed header claims " + std::to_string(sizes[1]) +
                    " uncompressed bytes, POINTS x point size is " + std::to_string(data_bytes));
    if (sizes[0] == 0 || sizes[0] > remaining - 8)
      bad(path, "PCD binary_compressed block of " + std::to_string(sizes[0]) +
                    " bytes does not fit the " + std::to_string(remaining - 8) +
                    " bytes left in the file");
  } else {
    bad(path,
        "PCD DATA must be ascii, binary or binary_compressed, got '" + mode.substr(0, 40) + "'");
  }
}

void checkPly(const std::string& path, uint64_t file_size) {
  std::ifstream in(path, std::ios::binary);
  uint64_t data_offset = 0;
  const auto lines = readHeader(path, in, "end_header", &data_offset);
  if (lines.empty() || lines[0] != "ply") bad(path, "not a PLY file (first line is not 'ply')");
  static const std::map<std::string, int> kTypeSize = {
      {"char", 1},  {"uchar", 1},  {"short", 2},   {"ushort", 2}, {"int", 4},   {"uint", 4},
      {"float", 4}, {"double", 8}, {"int8", 1},    {"uint8", 1},  {"int16", 2}, {"uint16", 2},
      {"int32", 4}, {"uint32", 4}, {"float32", 4}, {"float64", 8}};
  std::string format, element;
  uint64_t vertices = 0, vertex_bytes = 0;
  bool have_vertex = false;
  std::set<std::string> vertex_props;
  for (size_t i = 1; i < lines.size(); ++i) {
    const auto w = words(lines[i]);
    const std::string where = "PLY header line " + std::to_string(i + 1) + ": ";
    if (w.empty() || w[0] == "comment" || w[0] == "obj_info" || w[0] == "end_header") continue;
    if (w[0] == "format") {
      if (w.size() != 3 ||
          (w[1] != "ascii" && w[1] != "binary_little_endian" && w[1] != "binary_big_endian"))
        bad(path, where + "unknown format '" + lines[i].substr(0, 60) + "'");
      format = w[1];
    } else if (w[0] == "element") {
      uint64_t cnt = 0;
      if (w.size() != 3 || !parseCount(w[2], &cnt))
        bad(path, where + "expected 'element NAME COUNT'");
      element = w[1];
      if (element == "vertex") {
        if (have_vertex) bad(path, where + "a second vertex element");
        have_vertex = true;
        vertices = cnt;
      }
    } else if (w[0] == "property") {
      if (element.empty()) bad(path, where + "property before any element");
      const bool list = w.size() >= 2 && w[1] == "list";
      if (list ? (w.size() != 5 || !kTypeSize.count(w[2]) || !kTypeSize.count(w[3]))
               : (w.size() != 3 || !kTypeSize.count(w[1])))
        bad(path, where + "malformed property '" + lines[i].substr(0, 60) + "'");
      if (element == "vertex") {
        if (!list) {
          vertex_bytes += static_cast<uint64_t>(kTypeSize.at(w[1]));
          if (!vertex_props.insert(w[2]).second)
            bad(path, where + "vertex property '" + w[2] + "' appears twice");
        }
      }
    } else {
      bad(path, where + "unknown PLY keyword '" + w[0].substr(0, 40) + "'");
    }
  }
  if (format.empty()) bad(path, "PLY header has no format line");
  if (!have_vertex) bad(path, "PLY has no vertex element");
  for (const char* c : {"x", "y", "z"})
    if (!vertex_props.count(c))
      bad(path, std::string("PLY vertex element has no '") + c + "' property");
  if (vertices == 0) bad(path, "PLY has no vertices");
  if (vertices > kMaxPoints)
    bad(path, "PLY has " + std::to_string(vertices) + " vertices, more than this tool reads (" +
                  std::to_string(kMaxPoints) + ")");
  const uint64_t remaining = file_size >= data_offset ? file_size - data_offset : 0;
  // A lower bound: a digit and a separator per ascii value, the scalar properties in binary.
  const uint64_t needed =
      format == "ascii" ? 2 * vertices * vertex_props.size() : vertices * vertex_bytes;
  if (remaining < needed)
    bad(path, "PLY declares " + std::to_string(vertices) + " vertices but has only " +
                  std::to_string(remaining) + " bytes of data (truncated?)");
}

}  // namespace

std::vector<Vec3> loadPointCloud(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    throw std::runtime_error("cannot read point cloud '" + path + "': no such file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  pcl::PointCloud<pcl::PointXYZ> cloud;
  int rc = -1;
  if (ext != ".pcd" && ext != ".ply")
    throw std::runtime_error("cannot read point cloud '" + path +
                             "': unknown extension (expected .ply or .pcd)");
  const uint64_t file_size = fs::file_size(path, ec);
  if (ec) bad(path, ec.message());
  if (ext == ".pcd")
    checkPcd(path, file_size);
  else
    checkPly(path, file_size);
  // PCL prints its own diagnostics to stderr; the caller gets one exception message instead.
  const pcl::console::VERBOSITY_LEVEL level = pcl::console::getVerbosityLevel();
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  rc = ext == ".pcd" ? pcl::io::loadPCDFile(path, cloud) : pcl::io::loadPLYFile(path, cloud);
  pcl::console::setVerbosityLevel(level);
  if (rc < 0) throw std::runtime_error("cannot read point cloud '" + path + "': parse error");
  std::vector<Vec3> out;
  out.reserve(cloud.size());
  for (const auto& p : cloud.points) {
    const Vec3 v(p.x, p.y, p.z);
    if (v.allFinite()) out.push_back(v);
  }
  if (out.empty()) throw std::runtime_error("point cloud '" + path + "' has no finite points");
  return out;
}

void savePointCloudPcd(const std::string& path, const std::vector<Vec3>& points) {
  pcl::PointCloud<pcl::PointXYZ> cloud;
  cloud.reserve(points.size());
  for (const auto& p : points)
    cloud.push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                  static_cast<float>(p.z())));
  cloud.width = static_cast<uint32_t>(cloud.size());
  cloud.height = 1;
  const std::string tmp = path + ".tmp";
  if (cloud.empty() || pcl::io::savePCDFileBinary(tmp, cloud) < 0)
    throw std::runtime_error("cannot write map '" + tmp + "'" +
                             (cloud.empty() ? std::string(": the map is empty") : ""));
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec)
    throw std::runtime_error("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
}

}  // namespace lidar
}  // namespace superodom
