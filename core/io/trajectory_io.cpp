#include "core/io/trajectory_io.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/io/atomic_file.h"

namespace superodom {
namespace {

[[noreturn]] void fail(const std::string& path, size_t line, const std::string& what) {
  throw TrajectoryFormatError(path + ":" + std::to_string(line) + ": " + what);
}

std::ifstream openOrThrow(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw TrajectoryFormatError(path + ": cannot open trajectory file");
  return in;
}

// Splits on whitespace and commas (EuRoC CSVs have ", " separators).
std::vector<std::string> tokenize(const std::string& line) {
  std::vector<std::string> tokens;
  std::string cur;
  for (char c : line) {
    if (c == ',' || c == ' ' || c == '\t' || c == '\r') {
      if (!cur.empty()) tokens.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(c);
    }
  }
  if (!cur.empty()) tokens.push_back(cur);
  return tokens;
}

bool isSkippable(const std::string& line) {
  for (char c : line) {
    if (c == '#') return true;
    if (c != ' ' && c != '\t' && c != '\r') return false;
  }
  return true;
}

double toDouble(const std::string& tok, const std::string& path, size_t line) {
  char* end = nullptr;
  const double v = std::strtod(tok.c_str(), &end);
  if (end == tok.c_str() || *end != '\0' || !std::isfinite(v)) {
    fail(path, line, "not a finite number: '" + tok + "'");
  }
  return v;
}

Eigen::Quaterniond normalisedOrThrow(double w, double x, double y, double z,
                                     const std::string& path, size_t line) {
  Eigen::Quaterniond q(w, x, y, z);
  const double n = q.norm();
  if (!(n > 1e-6)) fail(path, line, "zero quaternion");
  q.coeffs() /= n;
  return q;
}

}  // namespace

sod_time_ns parseSecondsToNs(const std::string& text) {
  const char* s = text.c_str();
  char* end = nullptr;
  // long double carries a 64-bit mantissa on x86-64: 1 ns resolution up to ~9e9 s.
  const long double sec = std::strtold(s, &end);
  if (end == s || *end != '\0' || !std::isfinite(static_cast<double>(sec))) {
    throw std::invalid_argument("not a time in seconds: '" + text + "'");
  }
  if (std::fabs(static_cast<double>(sec)) > 9.2e9) {
    throw std::invalid_argument("time out of range: '" + text + "'");
  }
  return static_cast<sod_time_ns>(std::llroundl(sec * 1e9L));
}

std::string formatNsAsSeconds(sod_time_ns t) {
  const bool neg = t < 0;
  const unsigned long long a =
      neg ? 0ULL - static_cast<unsigned long long>(t) : static_cast<unsigned long long>(t);
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%s%llu.%09llu", neg ? "-" : "", a / 1000000000ULL,
                a % 1000000000ULL);
  return buf;
}

std::vector<StampedPose> readTumTrajectory(const std::string& path) {
  std::ifstream in = openOrThrow(path);
  std::vector<StampedPose> out;
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (isSkippable(line)) continue;
    const auto tok = tokenize(line);
    if (tok.size() != 8) {
      fail(path, n, "expected 8 values 't x y z qx qy qz qw', got " + std::to_string(tok.size()));
    }
    StampedPose sp;
    try {
      sp.t = parseSecondsToNs(tok[0]);
    } catch (const std::invalid_argument& e) {
      fail(path, n, e.what());
    }
    sp.p = {toDouble(tok[1], path, n), toDouble(tok[2], path, n), toDouble(tok[3], path, n)};
    sp.q = normalisedOrThrow(toDouble(tok[7], path, n), toDouble(tok[4], path, n),
                             toDouble(tok[5], path, n), toDouble(tok[6], path, n), path, n);
    out.push_back(sp);
  }
  if (out.empty()) throw TrajectoryFormatError(path + ": no poses in TUM file");
  return out;
}

std::vector<StampedPose> readKittiTrajectory(const std::string& path, const std::string& times_path,
                                             std::vector<Eigen::Matrix3d>* raw_rotations) {
  if (raw_rotations) raw_rotations->clear();
  std::ifstream in = openOrThrow(path);
  std::vector<StampedPose> out;
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (isSkippable(line)) continue;
    const auto tok = tokenize(line);
    if (tok.size() != 12) {
      fail(path, n, "expected 12 values (row-major 3x4 [R|t]), got " + std::to_string(tok.size()));
    }
    Eigen::Matrix3d R;
    Eigen::Vector3d t;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) R(r, c) = toDouble(tok[4 * r + c], path, n);
      t(r) = toDouble(tok[4 * r + 3], path, n);
    }
    // Project onto SO(3): KITTI files carry 7-digit rotations that are not exactly orthonormal.
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d Rp = svd.matrixU() * svd.matrixV().transpose();
    if (Rp.determinant() < 0) fail(path, n, "rotation block has negative determinant");
    StampedPose sp;
    sp.t = static_cast<sod_time_ns>(out.size()) * 100000000LL;  // index * 0.1 s
    sp.p = t;
    sp.q = Eigen::Quaterniond(Rp).normalized();
    out.push_back(sp);
    if (raw_rotations) raw_rotations->push_back(R);
  }
  if (out.empty()) throw TrajectoryFormatError(path + ": no poses in KITTI file");
  if (!times_path.empty()) {
    std::ifstream tin = openOrThrow(times_path);
    size_t k = 0, tn = 0;
    while (std::getline(tin, line)) {
      ++tn;
      if (isSkippable(line)) continue;
      const auto tok = tokenize(line);
      if (tok.size() != 1) fail(times_path, tn, "expected one time [s] per line");
      if (k >= out.size()) {
        fail(times_path, tn,
             "more times than the " + std::to_string(out.size()) + " poses in " + path);
      }
      try {
        out[k++].t = parseSecondsToNs(tok[0]);
      } catch (const std::invalid_argument& e) {
        fail(times_path, tn, e.what());
      }
    }
    if (k != out.size()) {
      throw TrajectoryFormatError(times_path + ": " + std::to_string(k) + " times for " +
                                  std::to_string(out.size()) + " poses in " + path);
    }
  }
  return out;
}

std::vector<StampedPose> readEurocGroundTruth(const std::string& path) {
  std::ifstream in = openOrThrow(path);
  std::vector<StampedPose> out;
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (isSkippable(line)) continue;
    const auto tok = tokenize(line);
    if (tok.size() < 8) {
      fail(path, n,
           "expected at least 8 columns 't[ns], px, py, pz, qw, qx, qy, qz', got " +
               std::to_string(tok.size()));
    }
    StampedPose sp;
    char* end = nullptr;
    const long long t = std::strtoll(tok[0].c_str(), &end, 10);
    if (end == tok[0].c_str() || *end != '\0') {
      fail(path, n, "timestamp is not an integer in nanoseconds: '" + tok[0] + "'");
    }
    sp.t = t;
    sp.p = {toDouble(tok[1], path, n), toDouble(tok[2], path, n), toDouble(tok[3], path, n)};
    sp.q = normalisedOrThrow(toDouble(tok[4], path, n), toDouble(tok[5], path, n),
                             toDouble(tok[6], path, n), toDouble(tok[7], path, n), path, n);
    out.push_back(sp);
  }
  if (out.empty()) throw TrajectoryFormatError(path + ": no poses in EuRoC ground-truth file");
  return out;
}

std::vector<StampedPose> readTrajectory(const std::string& path, const std::string& format,
                                        const std::string& times_path) {
  if (format == "tum") return readTumTrajectory(path);
  if (format == "kitti") return readKittiTrajectory(path, times_path);
  if (format == "euroc") return readEurocGroundTruth(path);
  throw TrajectoryFormatError(path + ": unknown trajectory format '" + format +
                              "' (expected tum, kitti or euroc)");
}

std::string formatTumTrajectory(const std::vector<StampedPose>& poses) {
  std::string s;
  s.reserve(poses.size() * 100);
  char buf[256];
  for (const auto& sp : poses) {
    const Eigen::Quaterniond q = sp.q.normalized();
    std::snprintf(buf, sizeof(buf), " %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", sp.p.x(), sp.p.y(),
                  sp.p.z(), q.x(), q.y(), q.z(), q.w());
    s += formatNsAsSeconds(sp.t);
    s += buf;
  }
  return s;
}

void writeTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses) {
  writeFileAtomically(path, formatTumTrajectory(poses));
}

}  // namespace superodom
