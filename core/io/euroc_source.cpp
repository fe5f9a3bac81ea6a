#include "core/io/euroc_source.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>

#include "core/io/image_header.h"

namespace fs = std::filesystem;

namespace superodom {
namespace {

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else if (c != ' ' && c != '\r' && c != '\t') {
      cur.push_back(c);
    }
  }
  out.push_back(cur);
  return out;
}

[[noreturn]] void csvFail(const fs::path& file, size_t line, const std::string& what) {
  throw SourceError(file.string() + ":" + std::to_string(line) + ": " + what);
}

sod_time_ns parseStamp(const std::string& tok, const fs::path& file, size_t line) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(tok.c_str(), &end, 10);
  if (tok.empty() || *end != '\0' || errno != 0) {
    csvFail(file, line, "timestamp '" + tok + "' is not an integer in nanoseconds");
  }
  return v;
}

double parseValue(const std::string& tok, const fs::path& file, size_t line) {
  char* end = nullptr;
  const double v = std::strtod(tok.c_str(), &end);
  if (tok.empty() || *end != '\0' || !std::isfinite(v)) {
    csvFail(file, line, "'" + tok + "' is not a finite number");
  }
  return v;
}

template <typename Fn>
void forEachRow(const fs::path& file, size_t columns, Fn fn) {
  std::ifstream in(file);
  if (!in) throw SourceError(file.string() + ": cannot open");
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#' || line == "\r") continue;
    const auto tok = splitCsv(line);
    if (tok.size() != columns) {
      csvFail(
          file, n,
          "expected " + std::to_string(columns) + " columns, got " + std::to_string(tok.size()));
    }
    fn(tok, n);
  }
}

fs::path resolveMav0(const std::string& path) {
  const fs::path p(path);
  if (fs::is_directory(p / "mav0")) return p / "mav0";
  if (fs::is_directory(p) && (fs::exists(p / "imu0") || fs::exists(p / "cam0"))) return p;
  throw SourceError(path + ": not an EuRoC folder (no mav0/, imu0/ or cam0/ inside)");
}

cv::FileStorage openYaml(const fs::path& file) {
  try {
    cv::FileStorage fsr(file.string(), cv::FileStorage::READ | cv::FileStorage::FORMAT_YAML);
    if (!fsr.isOpened()) throw SourceError(file.string() + ": cannot open");
    return fsr;
  } catch (const cv::Exception& e) {
    throw SourceError(file.string() + ": cannot parse YAML: " + e.what());
  }
}

std::vector<double> readSeq(const cv::FileNode& n, const fs::path& file, const std::string& key,
                            size_t expected) {
  if (n.empty() || !n.isSeq()) throw SourceError(file.string() + ": " + key + " missing");
  std::vector<double> v;
  for (const auto& e : n) v.push_back(static_cast<double>(e));
  if (expected && v.size() != expected) {
    throw SourceError(file.string() + ": " + key + " has " + std::to_string(v.size()) +
                      " values, expected " + std::to_string(expected));
  }
  return v;
}

double readNumber(const cv::FileNode& n, const fs::path& file, const std::string& key) {
  if (n.empty() || !n.isReal()) {
    if (!n.empty() && n.isInt()) return static_cast<int>(n);
    throw SourceError(file.string() + ": " + key + " missing or not a number");
  }
  return static_cast<double>(n);
}

// An image file name from a camera CSV names a file inside that camera's data/ folder: no
// absolute path, no '..' component, no control characters (a CSV must not make the reader open
// files elsewhere on the machine).
void checkImageName(const std::string& name, const fs::path& csv, size_t line) {
  if (name.empty()) csvFail(csv, line, "empty image file name");
  for (unsigned char c : name)
    if (c < 0x20 || c == 0x7F) csvFail(csv, line, "image file name contains a control character");
  const fs::path p(name);
  bool dotdot = false;
  for (const auto& part : p) dotdot |= part == "..";
  if (p.is_absolute() || dotdot)
    csvFail(csv, line,
            "image file name '" + name + "' leaves the camera's data/ folder (absolute or '..')");
}

struct CamRow {
  sod_time_ns t;
  std::string file;
  size_t line;
};

class EurocSource : public OrderedSource {
 public:
  EurocSource(const SourceConfig& cfg, const std::map<std::string, double>& offsets)
      : OrderedSource(cfg, offsets), mav0_(resolveMav0(cfg.path)) {
    std::map<std::string, std::string> folders = cfg.topics;
    if (folders.empty()) {
      for (const auto& [dir, name] : std::map<std::string, std::string>{
               {"imu0", "imu"}, {"cam0", "cam0"}, {"cam1", "cam1"}}) {
        if (fs::is_directory(mav0_ / dir)) folders[dir] = name;
      }
    }
    begin_ = INT64_MAX;
    end_ = INT64_MIN;
    for (const auto& [dir, sensor] : folders) {
      // A folder of mav0 (imu0, cam0, ...): one plain name, never a path out of it.
      if (dir.empty() || dir == "." || dir == ".." || dir.find('/') != std::string::npos ||
          dir.find('\0') != std::string::npos)
        throw SourceError(mav0_.string() + ": '" + dir + "' (source.topics) is not a folder name " +
                          "of mav0 (expected e.g. imu0, cam0)");
      const fs::path d = mav0_ / dir;
      const fs::path csv = d / "data.csv";
      if (!fs::exists(csv)) {
        throw SourceError(csv.string() + ": missing (EuRoC folder '" + dir + "' requested for " +
                          sensor + ")");
      }
      Stream s;
      s.sensor = sensor;
      s.folder = d;
      s.is_imu = dir.rfind("imu", 0) == 0;
      if (s.is_imu) {
        forEachRow(csv, 7, [&](const std::vector<std::string>& tok, size_t line) {
          ImuRow r;
          r.t = parseStamp(tok[0], csv, line);
          for (int k = 0; k < 3; ++k) r.imu.gyro[k] = parseValue(tok[1 + k], csv, line);
          for (int k = 0; k < 3; ++k) r.imu.acc[k] = parseValue(tok[4 + k], csv, line);
          s.imu.push_back(r);
        });
      } else {
        forEachRow(csv, 2, [&](const std::vector<std::string>& tok, size_t line) {
          checkImageName(tok[1], csv, line);
          s.cam.push_back({parseStamp(tok[0], csv, line), tok[1], line});
        });
      }
      sortRows(s, csv);
      kinds_[sensor] = {"EuRoC folder " + dir, s.is_imu ? "IMU CSV" : "camera images",
                        s.is_imu ? uint32_t{SOD_MEAS_IMU} : uint32_t{SOD_MEAS_IMAGE}};
      const size_t n = s.is_imu ? s.imu.size() : s.cam.size();
      if (n == 0) throw SourceError(csv.string() + ": no data rows");
      begin_ = std::min(begin_, s.stamp(0));
      end_ = std::max(end_, s.stamp(n - 1));
      bool is_right = false;
      for (const auto& [l, r] : cfg.stereo_pairs) is_right |= (r == sensor);
      if (!is_right) sensors_.push_back(sensor);
      streams_.push_back(std::move(s));
    }
    if (streams_.empty()) throw SourceError(mav0_.string() + ": no imu0/cam0/cam1 folders");
    initCrop();
  }

  sod_time_ns startTime() const override { return begin_; }
  sod_time_ns endTime() const override { return end_; }
  std::vector<std::string> sensors() const override { return sensors_; }
  std::map<std::string, StreamKind> streamKinds() const override { return kinds_; }
  std::string typeNamesOf(uint32_t kinds) const override {
    std::string s;
    if (kinds & SOD_MEAS_IMU) s = "an IMU folder (imu0)";
    if (kinds & SOD_MEAS_IMAGE)
      s += (s.empty() ? "" : " or ") + std::string("a camera folder (cam0)");
    return s.empty() ? "a stream EuRoC does not record (" + Source::typeNamesOf(kinds) + ")" : s;
  }

 protected:
  bool readRaw(Measurement& out) override {
    while (true) {
      // k-way merge of the streams by stamp (each CSV is in time order).
      Stream* best = nullptr;
      for (auto& s : streams_) {
        if (s.next < s.size() && (!best || s.stamp(s.next) < best->stamp(best->next))) best = &s;
      }
      if (!best) return false;
      const size_t i = best->next++;
      out = Measurement{};
      out.sensor = best->sensor;
      out.t = best->stamp(i);
      if (best->is_imu) {
        out.kind = SOD_MEAS_IMU;
        out.imu = best->imu[i].imu;
        return true;
      }
      // Skip decoding images well before the crop (1 s covers any sane time offset).
      const bool before = cropBegin() > INT64_MIN / 2 && out.t < cropBegin() - 1000000000LL;
      const bool after = cropEnd() < INT64_MAX / 2 && out.t > cropEnd() + 1000000000LL;
      if (before || after) {
        countSkipped(out.sensor, "outside_crop");
        continue;
      }
      const CamRow& row = best->cam[i];
      const fs::path file = best->folder / "data" / row.file;
      const std::string listed = " (listed in " + (best->folder / "data.csv").string() + ":" +
                                 std::to_string(row.line) + ")";
      // The size from the header, before decoding: a small file can decode to gigabytes.
      std::string why;
      const std::optional<ImageHeader> header = readImageHeader(file.string(), why);
      if (!header) {
        if (!fs::exists(file)) throw SourceError(file.string() + ": image missing" + listed);
        throw SourceError(file.string() + ": cannot read image: " + why + listed);
      }
      if (header->width == 0 || header->height == 0 || header->width > kMaxImageSide ||
          header->height > kMaxImageSide || header->width * header->height > kMaxImagePixels) {
        throw SourceError(file.string() + ": " + header->format + " image of " +
                          std::to_string(header->width) + " x " + std::to_string(header->height) +
                          " px is not decoded (limit " + std::to_string(kMaxImageSide) +
                          " px a side, " + std::to_string(kMaxImagePixels >> 20) + " Mi pixels)" +
                          listed);
      }
      cv::Mat img;
      try {
        img = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
      } catch (const cv::Exception& e) {
        throw SourceError(file.string() + ": cannot decode image: " + e.what());
      }
      if (img.empty()) throw SourceError(file.string() + ": image missing or unreadable" + listed);
      ImageData d;
      d.width = static_cast<uint32_t>(img.cols);
      d.height = static_cast<uint32_t>(img.rows);
      d.stride = d.width;
      d.encoding = SOD_IMAGE_MONO8;
      d.data.resize(static_cast<size_t>(d.stride) * d.height);
      for (int r = 0; r < img.rows; ++r) {
        std::copy(img.ptr<uint8_t>(r), img.ptr<uint8_t>(r) + img.cols,
                  d.data.begin() + static_cast<size_t>(r) * d.stride);
      }
      out.kind = SOD_MEAS_IMAGE;
      out.images.push_back(std::move(d));
      return true;
    }
  }

 private:
  struct ImuRow {
    sod_time_ns t;
    ImuData imu;
  };
  struct Stream {
    std::string sensor;
    fs::path folder;
    bool is_imu = false;
    std::vector<ImuRow> imu;
    std::vector<CamRow> cam;
    size_t next = 0;
    size_t size() const { return is_imu ? imu.size() : cam.size(); }
    sod_time_ns stamp(size_t i) const { return is_imu ? imu[i].t : cam[i].t; }
  };

  // The merge in readRaw() needs each stream in time order. EuRoC rows are keyed by their stamp
  // and carry no meaning in their order, so rows out of order (a CSV written in reverse, or
  // concatenated) are sorted, stably, with a warning in the source's events, instead of every
  // frame after the first being dropped as late.
  void sortRows(Stream& s, const fs::path& csv) {
    size_t back = 0;
    const size_t n = s.size();
    for (size_t i = 1; i < n; ++i) back += s.stamp(i) < s.stamp(i - 1);
    if (back == 0) return;
    if (s.is_imu)
      std::stable_sort(s.imu.begin(), s.imu.end(),
                       [](const ImuRow& a, const ImuRow& b) { return a.t < b.t; });
    else
      std::stable_sort(s.cam.begin(), s.cam.end(),
                       [](const CamRow& a, const CamRow& b) { return a.t < b.t; });
    logEvent("warning: " + csv.string() + ": " + std::to_string(back) + " of " + std::to_string(n) +
             " rows have a stamp before the previous row's: sorted by stamp");
  }

  fs::path mav0_;
  std::vector<Stream> streams_;
  std::vector<std::string> sensors_;
  std::map<std::string, StreamKind> kinds_;  // by sensor
  sod_time_ns begin_ = 0, end_ = 0;
};

Extrinsic readTbs(const cv::FileStorage& f, const fs::path& file) {
  const auto data = readSeq(f["T_BS"]["data"], file, "T_BS.data", 16);
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R(r, c) = data[4 * r + c];
    t(r) = data[4 * r + 3];
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d Rp = svd.matrixU() * svd.matrixV().transpose();
  if ((Rp - R).norm() > 1e-3 || Rp.determinant() < 0) {
    throw SourceError(file.string() + ": T_BS rotation block is not a rotation");
  }
  Extrinsic e;
  e.translation = t;
  e.rotation = Eigen::Quaterniond(Rp).normalized();
  return e;
}

}  // namespace

std::unique_ptr<Source> makeEurocSource(const SourceConfig& cfg,
                                        const std::map<std::string, double>& offsets_s) {
  return std::make_unique<EurocSource>(cfg, offsets_s);
}

EurocCameraCalibration readEurocCamera(const std::string& folder) {
  const fs::path file = fs::path(folder) / "sensor.yaml";
  cv::FileStorage f = openYaml(file);
  EurocCameraCalibration c;
  c.T_B_S = readTbs(f, file);
  c.camera_model = static_cast<std::string>(f["camera_model"]);
  c.distortion_model = static_cast<std::string>(f["distortion_model"]);
  const auto intr = readSeq(f["intrinsics"], file, "intrinsics", 4);
  std::copy(intr.begin(), intr.end(), c.intrinsics.begin());
  c.distortion = readSeq(f["distortion_coefficients"], file, "distortion_coefficients", 0);
  const auto res = readSeq(f["resolution"], file, "resolution", 2);
  if (!(res[0] > 0 && res[1] > 0)) throw SourceError(file.string() + ": resolution must be > 0");
  c.width = static_cast<uint32_t>(res[0]);
  c.height = static_cast<uint32_t>(res[1]);
  c.rate_hz = readNumber(f["rate_hz"], file, "rate_hz");
  return c;
}

ImuNoise readEurocImuNoise(const std::string& folder) {
  const fs::path file = fs::path(folder) / "sensor.yaml";
  cv::FileStorage f = openYaml(file);
  ImuNoise n;
  n.gyro_noise_density = readNumber(f["gyroscope_noise_density"], file, "gyroscope_noise_density");
  n.gyro_random_walk = readNumber(f["gyroscope_random_walk"], file, "gyroscope_random_walk");
  n.acc_noise_density =
      readNumber(f["accelerometer_noise_density"], file, "accelerometer_noise_density");
  n.acc_random_walk = readNumber(f["accelerometer_random_walk"], file, "accelerometer_random_walk");
  return n;
}

}  // namespace superodom
