// Fake sod_host_api for the visual plugin's tests: predict_state from ground truth plus a fixed-
// seed noise (so the prior is not perfect), preintegrate from the real EuRoC IMU with the ground-
// truth biases (core's ImuPreintegration), get_extrinsic from a table, and recording of factors
// and health reports (validated like the real host).
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Cholesky>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/imu/preintegration.h"
#include "euroc_slice.h"

namespace superodom::visual::test {

struct Health {
  int32_t state;
  sod_time_ns t;
  std::string reason;
};

class VioFakeHost {
 public:
  double sigma_p = 0.02, sigma_theta = 0.5 * M_PI / 180, sigma_v = 0.02;  // prior noise
  std::vector<GroundTruthRow> gt;
  std::vector<ImuSample> imu;
  std::map<std::string, sod_pose> extrinsics;
  std::vector<sod_factor> factors;
  std::vector<Health> health;
  std::vector<std::string> rejections;
  std::vector<std::string> logs;  // every message the plugin logged, any level

  VioFakeHost() {
    std::memset(&api, 0, sizeof(api));
    api.struct_size = sizeof(api);
    api.abi_major = SOD_ABI_VERSION_MAJOR;
    api.abi_minor = SOD_ABI_VERSION_MINOR;
    api.ctx = this;
    api.log = [](void* c, int32_t, const char* m) {
      static_cast<VioFakeHost*>(c)->logs.push_back(m ? m : "");
    };
    api.predict_state = [](void* c, sod_time_ns t, sod_imu_state* o) -> int32_t {
      return static_cast<VioFakeHost*>(c)->predict(t, o);
    };
    api.preintegrate = [](void* c, sod_time_ns t0, sod_time_ns t1, sod_imu_delta* o) -> int32_t {
      return static_cast<VioFakeHost*>(c)->preint(t0, t1, o);
    };
    api.submit_factor = [](void* c, const sod_factor* f) -> int32_t {
      auto* h = static_cast<VioFakeHost*>(c);
      Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f->covariance);
      Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(C);
      double qn = 0;
      for (double v : f->rotation) qn += v * v;
      if (!C.allFinite() || llt.info() != Eigen::Success || !(f->t0 < f->t1) ||
          std::abs(std::sqrt(qn) - 1) > 1e-6 || !C.isApprox(C.transpose(), 1e-9)) {
        h->rejections.push_back("invalid factor");
        return SOD_INVALID_ARGUMENT;
      }
      h->factors.push_back(*f);
      return SOD_OK;
    };
    api.report_health = [](void* c, int32_t s, sod_time_ns t, const char* r) {
      static_cast<VioFakeHost*>(c)->health.push_back({s, t, r ? r : ""});
    };
    api.get_extrinsic = [](void* c, const char* s, sod_pose* o) -> int32_t {
      auto* h = static_cast<VioFakeHost*>(c);
      auto it = h->extrinsics.find(s);
      if (it == h->extrinsics.end()) return SOD_INVALID_ARGUMENT;
      *o = it->second;
      return SOD_OK;
    };
  }

  void loadEuroc() {
    gt = loadGroundTruth();
    std::ifstream in(eurocDir() + "/imu0/data.csv");
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      for (char& c : line)
        if (c == ',') c = ' ';
      std::stringstream ss(line);
      ImuSample s;
      ss >> s.t >> s.gyro.x() >> s.gyro.y() >> s.gyro.z() >> s.acc.x() >> s.acc.y() >> s.acc.z();
      imu.push_back(s);
      if (s.t > gt.front().t + 5'000'000'000LL) break;  // the slice needs 2 s
    }
    for (int c = 0; c < 2; ++c) {
      const auto cam = loadEurocCamera(c);
      sod_pose p;
      const Eigen::Quaterniond q(cam.T_B_C.linear());
      for (int i = 0; i < 3; ++i) p.translation[i] = cam.T_B_C.translation()[i];
      p.rotation[0] = q.x();
      p.rotation[1] = q.y();
      p.rotation[2] = q.z();
      p.rotation[3] = q.w();
      extrinsics[c == 0 ? "cam0" : "cam0/1"] = p;
    }
  }

  const GroundTruthRow* gtAt(sod_time_ns t) const {
    for (const auto& r : gt)
      if (std::llabs(r.t - t) < 1'000'000) return &r;  // camera stamps are on the GT grid
    return nullptr;
  }

  int32_t predict(sod_time_ns t, sod_imu_state* o) {
    const GroundTruthRow* r = gtAt(t);
    if (!r) return SOD_UNAVAILABLE;
    std::mt19937 rng(static_cast<uint32_t>(t % 1000003));  // same answer for the same t
    std::normal_distribution<double> n(0, 1);
    const Eigen::Vector3d dp(n(rng), n(rng), n(rng)), dth(n(rng), n(rng), n(rng)),
        dv(n(rng), n(rng), n(rng));
    const Eigen::Vector3d p = r->p_W + sigma_p * dp;
    const Eigen::Quaterniond q =
        r->q_WB * Eigen::Quaterniond(Eigen::AngleAxisd(sigma_theta * dth.norm(), dth.normalized()));
    const Eigen::Vector3d v = r->v_W + sigma_v * dv;
    std::memset(o->covariance, 0, sizeof(o->covariance));
    for (int i = 0; i < 3; ++i) {
      o->p_W[i] = p[i];
      o->v_W[i] = v[i];
      o->b_a[i] = r->b_a[i];
      o->b_g[i] = r->b_g[i];
      o->covariance[i * 16] = sigma_p * sigma_p;
      o->covariance[(3 + i) * 16] = sigma_theta * sigma_theta;
      o->covariance[(6 + i) * 16] = sigma_v * sigma_v;
      o->covariance[(9 + i) * 16] = 0.01 * 0.01;
      o->covariance[(12 + i) * 16] = 0.001 * 0.001;
    }
    o->q_WB[0] = q.x();
    o->q_WB[1] = q.y();
    o->q_WB[2] = q.z();
    o->q_WB[3] = q.w();
    o->t = t;
    return SOD_OK;
  }

  int32_t preint(sod_time_ns t0, sod_time_ns t1, sod_imu_delta* o) {
    const GroundTruthRow* r = gtAt(t0);
    if (!r || imu.empty() || t1 <= t0) return SOD_UNAVAILABLE;
    ImuNoise noise;  // EuRoC ADIS16448 densities (the deployment defaults)
    const auto pi = ImuPreintegration::fromSamples(imu, t0, t1, r->b_a, r->b_g, noise);
    o->t0 = t0;
    o->t1 = t1;
    const Eigen::Quaterniond g = pi.gamma();
    for (int i = 0; i < 3; ++i) {
      o->alpha[i] = pi.alpha()[i];
      o->beta[i] = pi.beta()[i];
      o->bias_a[i] = r->b_a[i];
      o->bias_g[i] = r->b_g[i];
    }
    o->gamma[0] = g.x();
    o->gamma[1] = g.y();
    o->gamma[2] = g.z();
    o->gamma[3] = g.w();
    Eigen::Map<Eigen::Matrix<double, 9, 9, Eigen::RowMajor>>(o->covariance) = pi.covariance();
    using M3 = Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>;
    M3(o->d_alpha_d_ba) = pi.dAlphaDba();
    M3(o->d_alpha_d_bg) = pi.dAlphaDbg();
    M3(o->d_beta_d_ba) = pi.dBetaDba();
    M3(o->d_beta_d_bg) = pi.dBetaDbg();
    M3(o->d_gamma_d_bg) = pi.dGammaDbg();
    o->gravity_W[0] = 0;
    o->gravity_W[1] = 0;
    o->gravity_W[2] = -9.81;
    return SOD_OK;
  }

  sod_host_api api;
};

// The plugin's params for the EuRoC stereo pair.
inline std::string eurocParams() {
  auto cam = [](int i) {
    const auto c = loadEurocCamera(i).params;
    std::ostringstream s;
    s.precision(12);
    s << "{\"model\":\"pinhole-radtan\",\"resolution\":[" << c.width << "," << c.height
      << "],\"intrinsics\":[" << c.fx << "," << c.fy << "," << c.cx << "," << c.cy
      << "],\"distortion\":[" << c.distortion[0] << "," << c.distortion[1] << "," << c.distortion[2]
      << "," << c.distortion[3] << "]}";
    return s.str();
  };
  return "{\"camera\":" + cam(0) + ",\"camera_right\":" + cam(1) + "}";
}

inline sod_image_frame makeFrame(sod_time_ns t, const cv::Mat& l, const cv::Mat* r) {
  sod_image_frame f;
  std::memset(&f, 0, sizeof(f));
  f.struct_size = sizeof(f);
  f.t = t;
  f.num_views = r ? 2 : 1;
  const cv::Mat* v[2] = {&l, r};
  for (uint32_t i = 0; i < f.num_views; ++i) {
    f.views[i].struct_size = sizeof(sod_image_view);
    f.views[i].width = v[i]->cols;
    f.views[i].height = v[i]->rows;
    f.views[i].stride = static_cast<uint32_t>(v[i]->step);
    f.views[i].encoding = SOD_IMAGE_MONO8;
    f.views[i].data = v[i]->data;
  }
  return f;
}

}  // namespace superodom::visual::test
