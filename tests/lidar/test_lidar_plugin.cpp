// End-to-end: the built plugin module (dlopen, C ABI only) fed synthetic 16-ring sweeps of a box
// world seen from a moving body, through a fake sod_host_api whose predict_state answers from
// the known motion (with a drifting error, like an IMU). The emitted relative poses must match
// the true motion with SPD covariances; clouds without time_offset give exactly one warning;
// bad params and unknown sensors fail with one clear message.
#include "se3.h"
#include "synthetic_world.h"

#include <superodom/plugin_abi.h>

#include <dlfcn.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

namespace superodom {
namespace lidar {
namespace {

using namespace synthetic;  // NOLINT: the test's world

// ---- The fake host. ----
struct FakeHost {
  std::vector<sod_factor> factors;
  std::vector<std::pair<int, std::string>> logs;
  std::vector<std::pair<int, std::string>> health;
  bool predictions = true;

  static FakeHost* self(void* ctx) { return static_cast<FakeHost*>(ctx); }
  static void log(void* ctx, int32_t level, const char* m) {
    self(ctx)->logs.emplace_back(level, m);
  }
  static int32_t predict(void* ctx, sod_time_ns t, sod_imu_state* out) {
    if (!self(ctx)->predictions) return SOD_UNAVAILABLE;
    const double ts = static_cast<double>(t) / kNsPerS;
    const Pose T = predictedPose(ts);
    const Eigen::Quaterniond q(T.R);
    out->t = t;
    for (int i = 0; i < 3; ++i) out->p_W[i] = T.t(i);
    out->q_WB[0] = q.x(), out->q_WB[1] = q.y(), out->q_WB[2] = q.z(), out->q_WB[3] = q.w();
    std::memset(out->covariance, 0, sizeof(out->covariance));
    // Absolute uncertainty growing with time, like a propagated IMU state.
    for (int i = 0; i < 15; ++i) out->covariance[16 * i] = 1e-4 + (i < 3 ? 0.01 : 0.001) * ts;
    return SOD_OK;
  }
  static int32_t submit(void* ctx, const sod_factor* f) {
    self(ctx)->factors.push_back(*f);
    return SOD_OK;
  }
  static void reportHealth(void* ctx, int32_t state, sod_time_ns, const char* reason) {
    self(ctx)->health.emplace_back(state, reason);
  }
  static int32_t extrinsic(void*, const char* sensor, sod_pose* T) {
    if (std::string(sensor) != "velodyne") return SOD_INVALID_ARGUMENT;
    const Eigen::Quaterniond q(kT_B_L.R);
    for (int i = 0; i < 3; ++i) T->translation[i] = kT_B_L.t(i);
    T->rotation[0] = q.x(), T->rotation[1] = q.y(), T->rotation[2] = q.z(), T->rotation[3] = q.w();
    return SOD_OK;
  }
  sod_host_api api() {
    sod_host_api a;
    std::memset(&a, 0, sizeof(a));
    a.struct_size = sizeof(a);
    a.abi_major = SOD_ABI_VERSION_MAJOR;
    a.abi_minor = SOD_ABI_VERSION_MINOR;
    a.ctx = this;
    a.log = &log;
    a.predict_state = &predict;
    a.submit_factor = &submit;
    a.report_health = &reportHealth;
    a.get_extrinsic = &extrinsic;
    return a;
  }
  int countLogs(int level) const {
    int n = 0;
    for (const auto& l : logs) n += l.first == level;
    return n;
  }
};

// A submitted factor's pose (translation, quaternion x,y,z,w) and 6x6 covariance.
Pose poseOf(const sod_factor& f) {
  Pose T;
  T.t = Vec3(f.translation[0], f.translation[1], f.translation[2]);
  T.R = Eigen::Quaterniond(f.rotation[3], f.rotation[0], f.rotation[1], f.rotation[2])
            .toRotationMatrix();
  return T;
}
Mat6 covarianceOf(const sod_factor& f) {
  Mat6 C;
  for (int i = 0; i < 36; ++i) C(i / 6, i % 6) = f.covariance[i];
  return C;
}

class LidarPluginTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string path =
        std::string(SUPERODOM_BINARY_DIR) + "/lib/superodom/plugins/libsuperodom_lidar.so";
    handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    ASSERT_NE(handle_, nullptr) << dlerror();
    auto entry = reinterpret_cast<sod_plugin_entry_fn>(dlsym(handle_, SOD_PLUGIN_ENTRY_SYMBOL));
    ASSERT_NE(entry, nullptr);
    desc_ = entry();
    ASSERT_EQ(desc_->abi_major, SOD_ABI_VERSION_MAJOR);
    ASSERT_STREQ(desc_->id, "lidar");
  }
  void TearDown() override {
    if (handle_) dlclose(handle_);
  }
  void* create(FakeHost& host, const char* params) {
    api_ = host.api();
    void* inst = nullptr;
    char err[512] = {0};
    EXPECT_EQ(desc_->create(&api_, params, &inst, err, sizeof(err)), SOD_OK) << err;
    EXPECT_EQ(desc_->start(inst, err, sizeof(err)), SOD_OK) << err;
    return inst;
  }
  int32_t feed(void* inst, const std::string& sensor, int64_t t, const Sweep& s, bool with_time,
               std::string* error = nullptr) {
    sod_point_cloud c;
    std::memset(&c, 0, sizeof(c));
    c.struct_size = sizeof(c);
    c.t = t;
    c.num_points = static_cast<uint32_t>(s.offset.size());
    c.xyz = s.xyz.data();
    c.time_offset = with_time ? s.offset.data() : nullptr;
    c.ring = s.ring.data();
    sod_measurement m{sizeof(sod_measurement), SOD_MEAS_POINT_CLOUD, sensor.c_str(), &c};
    char err[512] = {0};
    const int32_t st = desc_->on_measurement(inst, &m, err, sizeof(err));
    if (error) *error = err;
    return st;
  }
  void* handle_ = nullptr;
  const sod_plugin_descriptor* desc_ = nullptr;
  sod_host_api api_;
};

TEST_F(LidarPluginTest, EmitsRelativePosesNearTruthWithSpdCovariance) {
  FakeHost host;
  void* inst = create(host, "{}");
  const int n = 8;
  for (int k = 0; k < n; ++k) {
    const int64_t t = 100 * 1000000LL * k;  // 10 Hz, sweep stamped at its start
    ASSERT_EQ(feed(inst, "velodyne", t, makeSweep(t, 0.4), true), SOD_OK);
  }
  char err[256];
  EXPECT_EQ(desc_->stop(inst, err, sizeof(err)), SOD_OK);
  desc_->destroy(inst);
  ASSERT_EQ(host.factors.size(), static_cast<size_t>(n - 1));
  double worst_t = 0, worst_r = 0, worst_pred_t = 0;
  for (const auto& f : host.factors) {
    EXPECT_EQ(f.kind, SOD_FACTOR_RELATIVE_POSE);
    ASSERT_LT(f.t0, f.t1);
    const double t0 = static_cast<double>(f.t0) / kNsPerS, t1 = static_cast<double>(f.t1) / kNsPerS;
    const Pose truth = truePose(t0).inverse() * truePose(t1);
    const Pose pred = predictedPose(t0).inverse() * predictedPose(t1);
    const Pose est = poseOf(f);
    if (std::getenv("LIDAR_TEST_VERBOSE"))
      std::cout << "factor " << t0 << "->" << t1 << " err_t " << (est.t - truth.t).transpose()
                << " err_r " << logSO3(truth.R.transpose() * est.R).transpose() << "\n";
    worst_t = std::max(worst_t, (est.t - truth.t).norm());
    worst_r = std::max(worst_r, logSO3(truth.R.transpose() * est.R).norm());
    worst_pred_t = std::max(worst_pred_t, (pred.t - truth.t).norm());
    const Mat6 C = covarianceOf(f);
    EXPECT_LT((C - C.transpose()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(Eigen::LLT<Mat6>(C).info(), Eigen::Success);
    EXPECT_LT(C.diagonal().maxCoeff(), 1e-3);  // the hall is well constrained
  }
  std::cout << "plugin e2e: worst relative error " << worst_t * 100 << " cm, "
            << worst_r * 180 / M_PI << " deg (IMU prediction alone: " << worst_pred_t * 100
            << " cm)\n";
  // Measured 1.2 cm / 0.12 deg per 10 cm step: the sparse 16-ring sampling biases the scan
  // matching slightly toward the previous sweep's rings (see plugins/lidar/README.md).
  EXPECT_LT(worst_t, 0.02);
  EXPECT_LT(worst_r, 0.2 * M_PI / 180);
  EXPECT_GT(worst_pred_t, 0.04);  // the scan matching corrected the IMU prediction
  EXPECT_EQ(host.countLogs(SOD_LOG_WARN), 0);
  for (const auto& h : host.health) EXPECT_EQ(h.first, SOD_HEALTH_OK) << h.second;
}

TEST_F(LidarPluginTest, CorridorReportsDegradedAlongXThenRecovers) {
  FakeHost host;
  void* inst = create(host, "{\"max_range\": 9.0}");
  for (int k = 0; k < 14; ++k) {
    const int64_t t = 100 * 1000000LL * k;
    ASSERT_EQ(feed(inst, "velodyne", t, makeSweep(t, 0.5, kCorridorWorld), true), SOD_OK);
  }
  desc_->destroy(inst);
  ASSERT_GE(host.health.size(), 2u);
  EXPECT_EQ(host.health.front().first, SOD_HEALTH_DEGRADED);
  EXPECT_NE(host.health.front().second.find("translation along x"), std::string::npos)
      << host.health.front().second;
  EXPECT_EQ(host.health.back().first, SOD_HEALTH_OK) << host.health.back().second;
  ASSERT_EQ(host.factors.size(), 13u);
  // While the end wall is out of range: the corridor axis (in B0: R_W_B0^T e_x) lies in the span
  // of the inflated translation directions, and across the corridor (y) the variance stays small.
  // (z can be inflated too: floor and ceiling rings are far apart in a one-ring-deep map, and
  // ring arcs are not used as lines, see multi_metric_icp.cpp.)
  int degenerate_factors = 0;
  for (const auto& f : host.factors) {
    const Mat6 C = covarianceOf(f);
    EXPECT_EQ(Eigen::LLT<Mat6>(C).info(), Eigen::Success);
    const Mat3 R_W_B0 = truePose(static_cast<double>(f.t0) / kNsPerS).R;
    const Vec3 axis_B0 = R_W_B0.transpose() * Vec3::UnitX();
    const Vec3 across_B0 = R_W_B0.transpose() * Vec3::UnitY();
    const Mat3 Ct = C.topLeftCorner<3, 3>();
    if (axis_B0.dot(Ct * axis_B0) < 10.0) continue;
    ++degenerate_factors;
    // The inflated variance is along the axis (not a mix with the observed directions).
    const Eigen::SelfAdjointEigenSolver<Mat3> es(Ct);
    Vec3 in_span = Vec3::Zero();
    for (int i = 0; i < 3; ++i)
      if (es.eigenvalues()(i) > 10.0)
        in_span += es.eigenvectors().col(i).dot(axis_B0) * es.eigenvectors().col(i);
    EXPECT_GT(in_span.norm(), 0.95);
    EXPECT_LT(across_B0.dot(Ct * across_B0), 1e-2);
  }
  EXPECT_GE(degenerate_factors, 3);
  const Mat6 L = covarianceOf(host.factors.back());
  EXPECT_LT(L.diagonal().maxCoeff(), 1e-3);  // the end wall is in range: x is observed again
  for (const auto& h : host.health) std::cout << "health " << h.first << ": " << h.second << "\n";
}

// params.factor "map_pose": the scan-to-map registrations as ABSOLUTE_POSE factors T_W_B. The
// map frame is the host's world frame at the first predicted scan, so the factors must equal the
// truth carried into that frame: T_W_B = T_pred(0) T_true(0)^-1 T_true(t).
TEST_F(LidarPluginTest, MapPoseFactorsAreAbsoluteInTheFirstPredictedFrame) {
  FakeHost host;
  host.predictions = false;  // before the IMU is initialised: no map, no factor, no complaint
  void* inst = create(host, R"({"factor": "map_pose"})");
  ASSERT_EQ(feed(inst, "velodyne", 0, makeSweep(0, 0.4), true), SOD_OK);
  ASSERT_EQ(feed(inst, "velodyne", 50000000, makeSweep(50000000, 0.4), true), SOD_OK);
  EXPECT_TRUE(host.factors.empty());
  EXPECT_TRUE(host.health.empty());
  host.predictions = true;
  const int n = 8;
  const int64_t t_first = 100000000;
  for (int k = 0; k < n; ++k) {
    const int64_t t = t_first + 100 * 1000000LL * k;
    ASSERT_EQ(feed(inst, "velodyne", t, makeSweep(t, 0.4), true), SOD_OK);
  }
  desc_->destroy(inst);
  ASSERT_EQ(host.factors.size(), static_cast<size_t>(n - 1));
  const double ts0 = static_cast<double>(t_first) / kNsPerS;
  const Pose T_W_true = predictedPose(ts0) * truePose(ts0).inverse();
  double worst_t = 0, worst_r = 0;
  for (const auto& f : host.factors) {
    EXPECT_EQ(f.kind, SOD_FACTOR_ABSOLUTE_POSE);
    const Pose truth = T_W_true * truePose(static_cast<double>(f.t1) / kNsPerS);
    const Pose est = poseOf(f);
    worst_t = std::max(worst_t, (est.t - truth.t).norm());
    worst_r = std::max(worst_r, logSO3(truth.R.transpose() * est.R).norm());
    const Mat6 C = covarianceOf(f);
    EXPECT_LT((C - C.transpose()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(Eigen::LLT<Mat6>(C).info(), Eigen::Success);
    EXPECT_LT(C.diagonal().maxCoeff(), 1e-3);  // the hall is well constrained
  }
  std::cout << "map pose: worst error " << worst_t * 100 << " cm, " << worst_r * 180 / M_PI
            << " deg\n";
  // Same bounds as the relative factors: each map pose is one registration against the map.
  EXPECT_LT(worst_t, 0.02);
  EXPECT_LT(worst_r, 0.2 * M_PI / 180);
  EXPECT_EQ(host.countLogs(SOD_LOG_WARN), 0);
}

// In the corridor the map pose carries (almost) no information along the axis, which is x of
// the map frame here: map_degenerate_variance, not the relative factors' degenerate_variance.
TEST_F(LidarPluginTest, MapPoseInACorridorHasNoInformationAlongTheAxis) {
  FakeHost host;
  void* inst = create(host, R"({"max_range": 9.0, "factor": "map_pose"})");
  for (int k = 0; k < 8; ++k) {
    const int64_t t = 100 * 1000000LL * k;
    ASSERT_EQ(feed(inst, "velodyne", t, makeSweep(t, 0.5, kCorridorWorld), true), SOD_OK);
  }
  desc_->destroy(inst);
  ASSERT_FALSE(host.health.empty());
  EXPECT_EQ(host.health.front().first, SOD_HEALTH_DEGRADED);
  EXPECT_NE(host.health.front().second.find("translation along x (translation in the map frame"),
            std::string::npos)
      << host.health.front().second;
  ASSERT_EQ(host.factors.size(), 7u);
  const Pose T_W_true = predictedPose(0.0) * truePose(0.0).inverse();
  const Vec3 axis_W = T_W_true.R * Vec3::UnitX();
  // While the end wall is out of range the axis carries map_degenerate_variance (1e6), not the
  // relative factors' 1e2. (In this one-ring-deep map z and pitch can be degenerate together,
  // and then x keeps only what the coupling leaves, ~1e3 m^2; y and pitch are not asserted here,
  // see CorridorReportsDegradedAlongXThenRecovers.)
  int axis_free = 0;
  for (const auto& f : host.factors) {
    const Mat6 C = covarianceOf(f);
    EXPECT_EQ(Eigen::LLT<Mat6>(C).info(), Eigen::Success);
    axis_free += axis_W.dot(C.topLeftCorner<3, 3>() * axis_W) > 0.9e6;
  }
  EXPECT_GE(axis_free, 3);
  const Mat6 L = covarianceOf(host.factors.back());
  EXPECT_LT(L.diagonal().maxCoeff(), 1e-3);  // the end wall is in range: x is observed again
  EXPECT_EQ(host.health.back().first, SOD_HEALTH_OK) << host.health.back().second;
  for (const auto& h : host.health) std::cout << "health " << h.first << ": " << h.second << "\n";
}

TEST_F(LidarPluginTest, CloudsWithoutTimeLogExactlyOneWarning) {
  FakeHost host;
  void* inst = create(host, "{}");
  for (int k = 0; k < 3; ++k) {
    const int64_t t = 100 * 1000000LL * k;
    ASSERT_EQ(feed(inst, "velodyne", t, makeSweep(t, 1.0), false), SOD_OK);
  }
  desc_->destroy(inst);
  ASSERT_EQ(host.countLogs(SOD_LOG_WARN), 1);
  for (const auto& l : host.logs)
    if (l.first == SOD_LOG_WARN) {
      EXPECT_NE(l.second.find("without deskew"), std::string::npos);
    }
  EXPECT_EQ(host.factors.size(), 2u);  // still processed
}

TEST_F(LidarPluginTest, BadParamsAndUnknownSensorFailWithOneClearMessage) {
  FakeHost host;
  api_ = host.api();
  void* inst = nullptr;
  char err[512] = {0};
  EXPECT_EQ(desc_->create(&api_, "{\"icp\": {\"max_iteratons\": 3}}", &inst, err, sizeof(err)),
            SOD_INVALID_ARGUMENT);
  EXPECT_NE(std::string(err).find("params/icp/max_iteratons: unknown key"), std::string::npos)
      << err;
  EXPECT_EQ(desc_->create(&api_, "{\"voxel_size\": -1}", &inst, err, sizeof(err)),
            SOD_INVALID_ARGUMENT);
  EXPECT_NE(std::string(err).find("params/voxel_size"), std::string::npos) << err;
  EXPECT_EQ(desc_->create(&api_, "{not json", &inst, err, sizeof(err)), SOD_INVALID_ARGUMENT);

  inst = create(host, "{}");
  std::string error;
  EXPECT_EQ(feed(inst, "unknown_lidar", 0, makeSweep(0, 2.0), true, &error), SOD_INVALID_ARGUMENT);
  EXPECT_NE(error.find("unknown_lidar"), std::string::npos) << error;
  desc_->destroy(inst);
}

TEST_F(LidarPluginTest, WritesTheMapAsPcdAtStop) {
  FakeHost host;
  const std::string path =
      (std::filesystem::temp_directory_path() / "superodom_lidar_test_map.pcd").string();
  std::filesystem::remove(path);
  const std::string params = "{\"map_output_pcd\": \"" + path + "\"}";
  void* inst = create(host, params.c_str());
  for (int k = 0; k < 2; ++k)
    ASSERT_EQ(feed(inst, "velodyne", 100000000LL * k, makeSweep(100000000LL * k, 1.0), true),
              SOD_OK);
  char err[256];
  ASSERT_EQ(desc_->stop(inst, err, sizeof(err)), SOD_OK) << err;
  desc_->destroy(inst);
  EXPECT_TRUE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  EXPECT_GT(std::filesystem::file_size(path), 1000u);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
