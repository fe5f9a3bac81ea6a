// BM_VioFrame: one 640x512 keyframe of the visual plugin, from tracking to the emitted factor
// (KLT front end + stereo + sliding-window solve + marginal covariance). A real EuRoC V1_01
// stereo pair is cropped to 640x512; the window is warmed up with the previous frames so that
// the measured frame runs a full window (8 keyframes, marginalisation).
#include <benchmark/benchmark.h>

#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "visual_odometry.h"

namespace {

using namespace superodom;

struct BenchHost {
  sod_host_api api;
  BenchHost() {
    std::memset(&api, 0, sizeof(api));
    api.struct_size = sizeof(api);
    api.abi_major = SOD_ABI_VERSION_MAJOR;
    api.ctx = this;
    api.predict_state = [](void*, sod_time_ns t, sod_imu_state* o) -> int32_t {
      // Hovering platform: identity pose, zero velocity, honest covariance.
      o->t = t;
      o->q_WB[3] = 1;
      for (int i = 0; i < 15; ++i) o->covariance[i * 16] = i < 6 ? 1e-4 : 1e-4;
      return SOD_OK;
    };
    api.preintegrate = [](void*, sod_time_ns t0, sod_time_ns t1, sod_imu_delta* o) -> int32_t {
      const double dt = (t1 - t0) * 1e-9;
      o->t0 = t0;
      o->t1 = t1;
      o->gamma[3] = 1;
      o->beta[2] = 9.81 * dt;  // specific force cancels gravity at rest
      o->alpha[2] = 0.5 * 9.81 * dt * dt;
      o->gravity_W[2] = -9.81;
      for (int i = 0; i < 9; ++i) o->covariance[i * 10] = 1e-6 * dt;
      return SOD_OK;
    };
    api.submit_factor = [](void*, const sod_factor*) -> int32_t { return SOD_OK; };
    api.get_extrinsic = [](void*, const char* s, sod_pose* o) -> int32_t {
      std::memset(o, 0, sizeof(*o));
      o->rotation[3] = 1;
      if (std::string(s) == "cam0/1") o->translation[0] = 0.11;  // ideal stereo pair
      return SOD_OK;
    };
  }
};

void BM_VioFrame(benchmark::State& state) {
  cv::setNumThreads(1);
  const std::string dir =
      std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data/euroc_v1_01_micro_kimera/mav0/";
  const std::vector<std::string> stamps = {"1403715273262142976", "1403715273312143104"};
  std::vector<cv::Mat> left, right;
  for (const auto& s : stamps) {
    cv::Mat l = cv::imread(dir + "cam0/data/" + s + ".png", cv::IMREAD_GRAYSCALE);
    cv::Mat r = cv::imread(dir + "cam1/data/" + s + ".png", cv::IMREAD_GRAYSCALE);
    if (l.empty() || r.empty()) {
      state.SkipWithError("EuRoC images not found");
      return;
    }
    // 752x480 -> 640x512: crop the width, pad the height by replicating the border rows.
    cv::Mat lp, rp;
    cv::copyMakeBorder(l(cv::Rect(56, 0, 640, 480)), lp, 16, 16, 0, 0, cv::BORDER_REFLECT);
    cv::copyMakeBorder(r(cv::Rect(56, 0, 640, 480)), rp, 16, 16, 0, 0, cv::BORDER_REFLECT);
    left.push_back(lp);
    right.push_back(rp);
  }
  visual::VisualOdometryParams p;
  p.camera.width = 640;
  p.camera.height = 512;
  p.camera.fx = p.camera.fy = 458.0;
  p.camera.cx = 320;
  p.camera.cy = 256;
  p.camera_right = p.camera;
  p.keyframes.max_interval_s = 0.04;  // every frame is a keyframe: the expensive path
  p.keyframes.min_interval_s = 0.0;
  BenchHost host;
  visual::VisualOdometry vo(Host(&host.api), p);
  sod_time_ns t = 1'000'000'000;
  auto frame = [&](int k) {
    sod_image_frame f;
    std::memset(&f, 0, sizeof(f));
    f.struct_size = sizeof(f);
    f.t = t;
    f.num_views = 2;
    const cv::Mat* v[2] = {&left[k], &right[k]};
    for (int i = 0; i < 2; ++i) {
      f.views[i] = {sizeof(sod_image_view), 640,       512, static_cast<uint32_t>(v[i]->step),
                    SOD_IMAGE_MONO8,        v[i]->data};
    }
    t += 50'000'000;
    return f;
  };
  for (int i = 0; i < 12; ++i) vo.onImage("cam0", frame(i % 2));  // fill the window
  int k = 0;
  for (auto _ : state) {
    vo.onImage("cam0", frame(k));
    k ^= 1;
  }
  state.counters["factors"] = vo.counters().factors;
  state.counters["keyframes"] = vo.counters().keyframes;
}
BENCHMARK(BM_VioFrame)->Unit(benchmark::kMillisecond)->Repetitions(5)->ReportAggregatesOnly(true);

}  // namespace
