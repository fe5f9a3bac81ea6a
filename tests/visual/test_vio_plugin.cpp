// The built module through dlopen (the real C ABI) with the fake host: degradation on black and
// textureless images (health FAILED with reasons, no factors), recovery when texture returns
// (after the re-initialisation hold: DEGRADED "re-initialising", no factor), finite factors with
// SPD covariances and increasing timestamps, and bad params rejected.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "vio_fake_host.h"

namespace superodom::visual {
namespace {

struct Module {
  void* lib = nullptr;
  const sod_plugin_descriptor* d = nullptr;
  Module() {
    lib = dlopen(SUPERODOM_VISUAL_PLUGIN_PATH, RTLD_NOW | RTLD_LOCAL);
    if (!lib) throw std::runtime_error(dlerror());
    auto entry = reinterpret_cast<sod_plugin_entry_fn>(dlsym(lib, SOD_PLUGIN_ENTRY_SYMBOL));
    if (!entry) throw std::runtime_error("no entry symbol");
    d = entry();
  }
  ~Module() { dlclose(lib); }
};

void feed(const sod_plugin_descriptor* d, void* inst, sod_time_ns t, const cv::Mat& l,
          const cv::Mat& r) {
  const sod_image_frame f = test::makeFrame(t, l, &r);
  sod_measurement m{sizeof(sod_measurement), SOD_MEAS_IMAGE, "cam0", &f};
  char err[256] = {0};
  ASSERT_EQ(d->on_measurement(inst, &m, err, sizeof(err)), SOD_OK) << err;
}

TEST(VioPlugin, DegradesOnDarkAndTexturelessAndRecovers) {
  Module mod;
  EXPECT_STREQ(mod.d->id, "visual");
  EXPECT_EQ(mod.d->consumes, static_cast<uint32_t>(SOD_MEAS_IMAGE | SOD_MEAS_POINT_CLOUD));
  test::VioFakeHost fh;
  fh.loadEuroc();
  void* inst = nullptr;
  char err[256] = {0};
  // The 12 frames after the outage hold ~4 keyframes: a hold of 3 leaves room for a factor.
  std::string params = test::eurocParams();
  params.insert(params.size() - 1, ",\"degradation\":{\"reinit_keyframes\":3}");
  ASSERT_EQ(mod.d->create(&fh.api, params.c_str(), &inst, err, sizeof(err)), SOD_OK) << err;
  ASSERT_EQ(mod.d->start(inst, err, sizeof(err)), SOD_OK);
  const auto L = test::loadEurocImageList(0), R = test::loadEurocImageList(1);
  const cv::Mat black(480, 752, CV_8UC1, cv::Scalar(3));
  cv::Mat wall(480, 752, CV_8UC1);
  cv::RNG rng(5);
  rng.fill(wall, cv::RNG::NORMAL, 190, 1.5);  // a white wall with sensor noise
  // Frames 0-11 real, 12-19 black, 20-27 white wall, 28-39 real again.
  std::vector<size_t> factors_at;
  for (size_t i = 0; i < L.size(); ++i) {
    const size_t before = fh.factors.size();
    if (i >= 12 && i < 20)
      feed(mod.d, inst, L[i].t, black, black);
    else if (i >= 20 && i < 28)
      feed(mod.d, inst, L[i].t, wall, wall);
    else
      feed(mod.d, inst, L[i].t, test::loadGray(L[i].file), test::loadGray(R[i].file));
    if (fh.factors.size() > before) factors_at.push_back(i);
  }
  ASSERT_EQ(mod.d->stop(inst, err, sizeof(err)), SOD_OK);
  mod.d->destroy(inst);

  for (size_t i : factors_at) EXPECT_TRUE(i < 12 || i >= 28) << "factor emitted at frame " << i;
  EXPECT_GE(std::count_if(factors_at.begin(), factors_at.end(), [](size_t i) { return i < 12; }),
            1);
  EXPECT_GE(std::count_if(factors_at.begin(), factors_at.end(), [](size_t i) { return i >= 28; }),
            1)
      << "recovers after the outage";
  bool dark = false, textureless = false, reinitialising = false, recovered = false;
  sod_time_ns reinit_t = 0;
  for (const auto& h : fh.health) {
    if (h.state == SOD_HEALTH_FAILED && h.reason.find("too dark: mean intensity 3/255") == 0)
      dark = true;
    if (h.state == SOD_HEALTH_FAILED && h.reason.find("textureless") == 0) textureless = true;
    if (dark && textureless && h.state == SOD_HEALTH_DEGRADED &&
        h.reason.find("re-initialising: ") == 0 && !reinitialising) {
      reinitialising = true;
      reinit_t = h.t;
    }
    if (reinitialising && h.state == SOD_HEALTH_OK) recovered = true;
  }
  EXPECT_TRUE(dark);
  EXPECT_TRUE(textureless);
  EXPECT_TRUE(reinitialising) << "the window refills before factors resume";
  EXPECT_TRUE(recovered);
  // No factor reaches back into the young window: the first one after the outage starts after
  // the re-initialisation began (at least two keyframes later).
  for (const auto& f : fh.factors) {
    if (f.t1 > L[20].t) {
      EXPECT_GE(f.t0, reinit_t);
    }
  }
  // Every factor valid: finite, SPD, increasing and non-overlapping in time.
  EXPECT_TRUE(fh.rejections.empty());
  for (size_t k = 0; k < fh.factors.size(); ++k) {
    const auto& f = fh.factors[k];
    EXPECT_LT(f.t0, f.t1);
    if (k > 0) {
      EXPECT_GE(f.t0, fh.factors[k - 1].t1);
    }
    Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f.covariance);
    EXPECT_TRUE(C.allFinite());
    using Solver = Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>>;
    EXPECT_GT(Solver(C).eigenvalues().minCoeff(), 0);
    // Honest size: the window knows the relative pose to better than a few cm / degrees.
    EXPECT_LT(std::sqrt(C(0, 0)), 0.05);
    EXPECT_LT(std::sqrt(C(3, 3)), 0.05);
  }
  // Every submitted factor is in the debug log with its exact values, in order (what
  // tools/factor_errors.py reads from `superodom run --verbose`): t0 t1 [ns], t, q (x, y, z, w),
  // the 36 covariance entries.
  const std::string tag = "visual: factor ";
  size_t k = 0;
  for (const auto& line : fh.logs) {
    if (line.rfind(tag, 0) != 0 || line.compare(tag.size(), 6, "before") == 0) continue;
    ASSERT_LT(k, fh.factors.size()) << "more factor lines than factors: " << line;
    const auto& f = fh.factors[k++];
    std::istringstream in(line.substr(tag.size()));
    long long t0 = 0, t1 = 0;
    in >> t0 >> t1;
    EXPECT_EQ(t0, f.t0);
    EXPECT_EQ(t1, f.t1);
    std::vector<double> v, want(f.translation, f.translation + 3);
    want.insert(want.end(), f.rotation, f.rotation + 4);
    want.insert(want.end(), f.covariance, f.covariance + 36);
    for (double x; in >> x;) v.push_back(x);
    EXPECT_EQ(v, want) << line;
  }
  EXPECT_EQ(k, fh.factors.size());
}

TEST(VioPlugin, RejectsBadParamsWithPath) {
  Module mod;
  test::VioFakeHost fh;
  void* inst = nullptr;
  char err[256] = {0};
  EXPECT_NE(mod.d->create(&fh.api, "{}", &inst, err, sizeof(err)), SOD_OK);
  EXPECT_NE(std::string(err).find("/camera"), std::string::npos) << err;
  const std::string typo =
      "{\"camera\":{\"resolution\":[640,480],\"intrinsics\":[400,400,320,240]},\"front_end\":"
      "{\"max_featurs\":100}}";
  EXPECT_NE(mod.d->create(&fh.api, typo.c_str(), &inst, err, sizeof(err)), SOD_OK);
  EXPECT_NE(std::string(err).find("/front_end/max_featurs: unknown key"), std::string::npos) << err;
  // A frame of the wrong size is an error with context, not a crash.
  const std::string ok = "{\"camera\":{\"resolution\":[640,480],\"intrinsics\":[400,400,320,240]}}";
  fh.loadEuroc();
  ASSERT_EQ(mod.d->create(&fh.api, ok.c_str(), &inst, err, sizeof(err)), SOD_OK) << err;
  const cv::Mat small(100, 100, CV_8UC1, cv::Scalar(100));
  const sod_image_frame f = test::makeFrame(1, small, nullptr);
  sod_measurement m{sizeof(sod_measurement), SOD_MEAS_IMAGE, "cam0", &f};
  EXPECT_EQ(mod.d->on_measurement(inst, &m, err, sizeof(err)), SOD_INVALID_ARGUMENT);
  EXPECT_NE(std::string(err).find("camera.resolution is 640x480"), std::string::npos) << err;
  mod.d->destroy(inst);
}

}  // namespace
}  // namespace superodom::visual
