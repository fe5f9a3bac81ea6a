// Reader of the EuRoC V1_01 micro slice in /work/shared/data (images, Kalibr sensor.yaml,
// IMU csv, vicon2gt ground truth) for the visual plugin's tests.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "camera_model.h"

namespace superodom::visual::test {

inline std::string dataDir() { return std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data"; }
inline std::string eurocDir() { return dataDir() + "/euroc_v1_01_micro_kimera/mav0"; }

// Numbers inside the first [...] after `key:` in a Kalibr yaml file.
inline std::vector<double> yamlList(const std::string& file, const std::string& key) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot open " + file);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string s = ss.str();
  size_t k = s.find("\n" + key + ":");
  if (k == std::string::npos) k = s.find(key + ":");
  if (k == std::string::npos) throw std::runtime_error(file + ": no key " + key);
  if (key == "T_BS") k = s.find("data:", k);
  const size_t a = s.find('[', k), b = s.find(']', a);
  std::string body = s.substr(a + 1, b - a - 1);
  for (char& c : body)
    if (c == ',') c = ' ';
  std::stringstream ns(body);
  std::vector<double> v;
  double x;
  while (ns >> x) v.push_back(x);
  return v;
}

struct EurocCamera {
  CameraParams params;
  Eigen::Isometry3d T_B_C = Eigen::Isometry3d::Identity();
};

inline EurocCamera loadEurocCamera(int index) {
  const std::string f = eurocDir() + "/cam" + std::to_string(index) + "/sensor.yaml";
  EurocCamera c;
  const auto res = yamlList(f, "resolution");
  const auto in = yamlList(f, "intrinsics");
  const auto d = yamlList(f, "distortion_coefficients");
  const auto T = yamlList(f, "T_BS");
  c.params.width = static_cast<int>(res.at(0));
  c.params.height = static_cast<int>(res.at(1));
  c.params.fx = in.at(0);
  c.params.fy = in.at(1);
  c.params.cx = in.at(2);
  c.params.cy = in.at(3);
  for (int i = 0; i < 4; ++i) c.params.distortion[i] = d.at(i);
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) M(r, k) = T.at(r * 4 + k);
  c.T_B_C.matrix() = M;
  return c;
}

struct EurocImage {
  int64_t t;
  std::string file;
};

inline std::vector<EurocImage> loadEurocImageList(int cam) {
  const std::string dir = eurocDir() + "/cam" + std::to_string(cam);
  std::ifstream in(dir + "/data.csv");
  if (!in) throw std::runtime_error("cannot open " + dir + "/data.csv");
  std::vector<EurocImage> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const size_t c = line.find(',');
    std::string name = line.substr(c + 1);
    while (!name.empty() && (name.back() == '\r' || name.back() == ' ')) name.pop_back();
    out.push_back({std::stoll(line.substr(0, c)), dir + "/data/" + name});
  }
  return out;
}

inline cv::Mat loadGray(const std::string& file) {
  cv::Mat m = cv::imread(file, cv::IMREAD_GRAYSCALE);
  if (m.empty()) throw std::runtime_error("cannot read image " + file);
  return m;
}

struct GroundTruthRow {
  int64_t t;
  Eigen::Vector3d p_W;
  Eigen::Quaterniond q_WB;
  Eigen::Vector3d v_W, b_g, b_a;
};

inline std::vector<GroundTruthRow> loadGroundTruth() {
  const std::string f = dataDir() + "/openvins_euroc_groundtruth/V1_01_easy.csv";
  std::ifstream in(f);
  if (!in) throw std::runtime_error("cannot open " + f);
  std::vector<GroundTruthRow> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    for (char& c : line)
      if (c == ',') c = ' ';
    std::stringstream ss(line);
    GroundTruthRow r;
    double v[16];
    ss >> r.t;
    for (double& x : v) ss >> x;
    r.p_W = Eigen::Vector3d(v[0], v[1], v[2]);
    r.q_WB = Eigen::Quaterniond(v[3], v[4], v[5], v[6]).normalized();
    r.v_W = Eigen::Vector3d(v[7], v[8], v[9]);
    r.b_g = Eigen::Vector3d(v[10], v[11], v[12]);
    r.b_a = Eigen::Vector3d(v[13], v[14], v[15]);
    out.push_back(r);
  }
  return out;
}

}  // namespace superodom::visual::test
