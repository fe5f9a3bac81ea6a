// Fake sod_host_api over a simulated run (core/sim, in memory): predict_state from the ground
// truth plus a smooth, fixed-seed error (the drift of a real IMU odometry is smooth, so relative
// motion over a few tenths of a second stays accurate, which is what deskewing relies on),
// preintegrate from the simulated IMU with the true biases (core's ImuPreintegration),
// get_extrinsic from the simulated rig, and recording of factors and health reports.
#pragma once

#include <superodom/plugin_abi.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "core/imu/preintegration.h"
#include "core/sim/simulator.h"

namespace superodom::visual::test {

struct SimHealth {
  int32_t state;
  sod_time_ns t;
  std::string reason;
};

class SimFakeHost {
 public:
  // Amplitudes of the prediction error (per axis) and the prior sigmas reported with it.
  double sigma_p = 0.05, sigma_theta = 0.5 * M_PI / 180, sigma_v = 0.05;
  std::vector<sod_factor> factors;
  std::vector<SimHealth> health;
  int rejections = 0;
  sod_host_api api;

  explicit SimFakeHost(const sim::SimulatedRun& run, uint32_t seed = 7) : run_(run) {
    for (const auto& m : run.measurements)
      if (m.kind == SOD_MEAS_IMU) {
        ImuSample s;
        s.t = m.t;
        s.gyro = Eigen::Vector3d(m.imu.gyro);
        s.acc = Eigen::Vector3d(m.imu.acc);
        imu_.push_back(s);
      }
    std::sort(imu_.begin(), imu_.end(),
              [](const ImuSample& a, const ImuSample& b) { return a.t < b.t; });
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0, 2 * M_PI);
    for (auto& ph : phase_) ph = u(rng);
    auto put = [this](const char* name, const Extrinsic& e) {
      sod_pose p;
      for (int i = 0; i < 3; ++i) p.translation[i] = e.translation[i];
      p.rotation[0] = e.rotation.x();
      p.rotation[1] = e.rotation.y();
      p.rotation[2] = e.rotation.z();
      p.rotation[3] = e.rotation.w();
      extrinsics_[name] = p;
    };
    put("camera", run.info.rig.camera.T_B_C);
    put("lidar", run.info.rig.lidar.T_B_L);

    std::memset(&api, 0, sizeof(api));
    api.struct_size = sizeof(api);
    api.abi_major = SOD_ABI_VERSION_MAJOR;
    api.abi_minor = SOD_ABI_VERSION_MINOR;
    api.ctx = this;
    api.log = [](void*, int32_t, const char*) {};
    api.predict_state = [](void* c, sod_time_ns t, sod_imu_state* o) -> int32_t {
      return static_cast<SimFakeHost*>(c)->predict(t, o);
    };
    api.preintegrate = [](void* c, sod_time_ns t0, sod_time_ns t1, sod_imu_delta* o) -> int32_t {
      return static_cast<SimFakeHost*>(c)->preint(t0, t1, o);
    };
    api.submit_factor = [](void* c, const sod_factor* f) -> int32_t {
      auto* h = static_cast<SimFakeHost*>(c);
      Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f->covariance);
      Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(C);
      if (!C.allFinite() || llt.info() != Eigen::Success || !(f->t0 < f->t1)) {
        ++h->rejections;
        return SOD_INVALID_ARGUMENT;
      }
      h->factors.push_back(*f);
      return SOD_OK;
    };
    api.report_health = [](void* c, int32_t s, sod_time_ns t, const char* r) {
      static_cast<SimFakeHost*>(c)->health.push_back({s, t, r ? r : ""});
    };
    api.get_extrinsic = [](void* c, const char* s, sod_pose* o) -> int32_t {
      auto* h = static_cast<SimFakeHost*>(c);
      auto it = h->extrinsics_.find(s);
      if (it == h->extrinsics_.end()) return SOD_INVALID_ARGUMENT;
      *o = it->second;
      return SOD_OK;
    };
  }

  // Ground truth at t (linear / slerp between the IMU-rate samples); false outside the run.
  bool truth(sod_time_ns t, sim::GroundTruthSample* g) const {
    const auto& gt = run_.ground_truth;
    if (gt.empty() || t < gt.front().t || t > gt.back().t) return false;
    auto it =
        std::lower_bound(gt.begin(), gt.end(), t,
                         [](const sim::GroundTruthSample& a, sod_time_ns b) { return a.t < b; });
    if (it == gt.begin()) {
      *g = *it;
      return true;
    }
    const auto& b = *it;
    const auto& a = *(it - 1);
    const double s = b.t == a.t ? 0.0 : static_cast<double>(t - a.t) / (b.t - a.t);
    *g = a;
    g->t = t;
    g->p_W = (1 - s) * a.p_W + s * b.p_W;
    g->q_W_B = a.q_W_B.slerp(s, b.q_W_B);
    g->v_W = (1 - s) * a.v_W + s * b.v_W;
    return true;
  }

  Eigen::Isometry3d truthPose(sod_time_ns t) const {
    sim::GroundTruthSample g;
    truth(t, &g);
    return Eigen::Translation3d(g.p_W) * g.q_W_B;
  }

  // Smooth prediction error: sinusoids of 3-7 s period with seeded phases.
  Eigen::Matrix<double, 9, 1> error(sod_time_ns t) const {
    const double ts = (t - run_.info.t0_ns) * 1e-9;
    Eigen::Matrix<double, 9, 1> e;
    for (int i = 0; i < 9; ++i) e(i) = std::sin(2 * M_PI * ts / (3.0 + 0.5 * i) + phase_[i]);
    return e;
  }

  int32_t predict(sod_time_ns t, sod_imu_state* o) const {
    sim::GroundTruthSample g;
    if (!truth(t, &g)) return SOD_UNAVAILABLE;
    const auto e = error(t);
    const Eigen::Vector3d dth = sigma_theta * e.segment<3>(3);
    const Eigen::Vector3d p = g.p_W + sigma_p * e.head<3>();
    const Eigen::Quaterniond q =
        g.q_W_B * Eigen::Quaterniond(Eigen::AngleAxisd(dth.norm(), dth.normalized()));
    const Eigen::Vector3d v = g.v_W + sigma_v * e.tail<3>();
    std::memset(o, 0, sizeof(*o));
    o->struct_size = sizeof(*o);
    o->t = t;
    for (int i = 0; i < 3; ++i) {
      o->p_W[i] = p[i];
      o->v_W[i] = v[i];
      o->b_a[i] = g.b_a[i];
      o->b_g[i] = g.b_g[i];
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
    return SOD_OK;
  }

  int32_t preint(sod_time_ns t0, sod_time_ns t1, sod_imu_delta* o) const {
    sim::GroundTruthSample g;
    if (!truth(t0, &g) || t1 <= t0 || imu_.empty() || t1 > imu_.back().t) return SOD_UNAVAILABLE;
    ImuNoise noise;
    const auto& ip = run_.info.rig.imu;
    noise.gyro_noise_density = ip.gyro_noise_density;
    noise.acc_noise_density = ip.acc_noise_density;
    noise.gyro_random_walk = ip.gyro_random_walk;
    noise.acc_random_walk = ip.acc_random_walk;
    const auto pi = ImuPreintegration::fromSamples(imu_, t0, t1, g.b_a, g.b_g, noise);
    std::memset(o, 0, sizeof(*o));
    o->struct_size = sizeof(*o);
    o->t0 = t0;
    o->t1 = t1;
    const Eigen::Quaterniond q = pi.gamma();
    for (int i = 0; i < 3; ++i) {
      o->alpha[i] = pi.alpha()[i];
      o->beta[i] = pi.beta()[i];
      o->bias_a[i] = g.b_a[i];
      o->bias_g[i] = g.b_g[i];
    }
    o->gamma[0] = q.x();
    o->gamma[1] = q.y();
    o->gamma[2] = q.z();
    o->gamma[3] = q.w();
    Eigen::Map<Eigen::Matrix<double, 9, 9, Eigen::RowMajor>>(o->covariance) = pi.covariance();
    using M3 = Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>;
    M3(o->d_alpha_d_ba) = pi.dAlphaDba();
    M3(o->d_alpha_d_bg) = pi.dAlphaDbg();
    M3(o->d_beta_d_ba) = pi.dBetaDba();
    M3(o->d_beta_d_bg) = pi.dBetaDbg();
    M3(o->d_gamma_d_bg) = pi.dGammaDbg();
    o->gravity_W[2] = -ip.gravity;
    return SOD_OK;
  }

 private:
  const sim::SimulatedRun& run_;
  std::vector<ImuSample> imu_;
  double phase_[9];
  std::map<std::string, sod_pose> extrinsics_;
};

// Delivers one simulated measurement to the plugin the way the host does: an image as a mono
// sod_image_frame stamped t + camera_offset (the deployment's sensor -> host clock offset), a
// point cloud only when feed_lidar. Returns true for an image.
template <class Odometry>
bool feedSimMeasurement(Odometry& vo, const Measurement& m, sod_time_ns camera_offset,
                        bool feed_lidar) {
  if (m.kind == SOD_MEAS_IMAGE) {
    const auto& im = m.images.front();
    sod_image_frame f;
    std::memset(&f, 0, sizeof(f));
    f.struct_size = sizeof(f);
    f.t = m.t + camera_offset;
    f.num_views = 1;
    f.views[0] = {sizeof(sod_image_view), im.width, im.height, im.stride, im.encoding,
                  im.data.data()};
    vo.onImage("camera", f);
    return true;
  }
  if (m.kind == SOD_MEAS_POINT_CLOUD && feed_lidar) {
    MeasurementView v(m);
    vo.onPointCloud("lidar", *static_cast<const sod_point_cloud*>(v.get()->payload));
  }
  return false;
}

// The rig's camera time offset (sensor clock -> host clock) [ns].
inline sod_time_ns simCameraOffsetNs(const sim::SimulatedRun& run) {
  return std::llround(run.info.rig.camera.time_offset_s * 1e9);
}

// Feeds every measurement of the run, in arrival order, through feedSimMeasurement.
template <class Odometry>
void replaySim(Odometry& vo, const sim::SimulatedRun& run, bool feed_lidar) {
  const sod_time_ns camera_offset = simCameraOffsetNs(run);
  for (const auto& m : run.measurements) feedSimMeasurement(vo, m, camera_offset, feed_lidar);
}

// The plugin's params for the simulated pinhole camera (intrinsics from the run's rig).
inline std::string simVisualParams(const sim::SimulationInfo& info, bool lidar_depth) {
  const auto& c = info.rig.camera;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "{\"camera\":{\"model\":\"pinhole-radtan\",\"resolution\":[%d,%d],"
                "\"intrinsics\":[%.6f,%.6f,%.6f,%.6f]},"
                "\"back_end\":{\"acc_random_walk\":%g,\"gyro_random_walk\":%g},"
                "\"lidar_depth\":{\"enabled\":%s}}",
                c.width, c.height, c.fx, c.fy, c.cx, c.cy, info.rig.imu.acc_random_walk,
                info.rig.imu.gyro_random_walk, lidar_depth ? "true" : "false");
  return buf;
}

}  // namespace superodom::visual::test
