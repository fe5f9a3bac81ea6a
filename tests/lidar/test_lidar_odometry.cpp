// Pipeline pieces of plugins/lidar: the extrinsic covariance map vs numerical differentiation,
// deskew against ground truth, the filters, params validation, and the align tool's exit codes.
#include "lidar_odometry.h"
#include "lidar_params.h"
#include "point_cloud_io.h"
#include "scan_preprocessing.h"
#include "synthetic_world.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>

namespace superodom {
namespace lidar {
namespace {

// xi = [dp, dtheta] with T (+) xi = (t + dp, R Exp(dtheta)); the inverse map.
Vec6 boxminus(const Pose& a, const Pose& b) {  // a (-) b
  Vec6 d;
  d.head<3>() = a.t - b.t;
  d.tail<3>() = logSO3(b.R.transpose() * a.R);
  return d;
}

// d f(T (+) xi) (-) f(T) / d xi at xi = 0 by central differences.
template <class F>
Mat6 numericalJacobian(const F& f, const Pose& T) {
  Mat6 Jn;
  const double h = 1e-6;
  for (int j = 0; j < 6; ++j) {
    Vec6 e = Vec6::Zero();
    e(j) = h;
    Jn.col(j) = (boxminus(f(T.boxplus(e)), f(T)) - boxminus(f(T.boxplus(-e)), f(T))) / (2 * h);
  }
  return Jn;
}

TEST(LidarOdometry, ExtrinsicConjugationJacobianMatchesNumericalDifferentiation) {
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Pose T_B_L = Pose::fromXyzRpy(n(rng), n(rng), n(rng), n(rng), n(rng), n(rng));
    const Pose T_in = Pose::fromXyzRpy(n(rng), n(rng), n(rng), 0.3 * n(rng), 0.3 * n(rng), n(rng));
    const auto f = [&](const Pose& T) { return T_B_L * T * T_B_L.inverse(); };
    const Mat6 J = extrinsicConjugationJacobian(T_B_L, T_in);
    const Mat6 Jn = numericalJacobian(f, T_in);
    EXPECT_LT((J - Jn).norm(), 1e-6) << J << "\n\n" << Jn;
  }
}

TEST(LidarOdometry, BodyPoseJacobianMatchesNumericalDifferentiation) {
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Pose T_L_B = Pose::fromXyzRpy(n(rng), n(rng), n(rng), n(rng), n(rng), n(rng));
    const Pose T_M_L =
        Pose::fromXyzRpy(5 * n(rng), 5 * n(rng), n(rng), 0.3 * n(rng), 0.3 * n(rng), n(rng));
    const auto f = [&](const Pose& T) { return T * T_L_B; };
    const Mat6 J = bodyPoseJacobian(T_M_L, T_L_B);
    const Mat6 Jn = numericalJacobian(f, T_M_L);
    EXPECT_LT((J - Jn).norm(), 1e-6) << J << "\n\n" << Jn;
  }
}

TEST(LidarOdometry, DeskewRecoversTheSweepAtItsReferenceTime) {
  using namespace synthetic;  // NOLINT
  const int64_t t = 300000000;
  const Sweep s = makeSweep(t, 1.0);
  std::vector<Vec3> pts(s.offset.size()), truth(s.offset.size());
  const Pose T_W_Lref = truePose(static_cast<double>(t) / kNsPerS) * kT_B_L;
  for (size_t i = 0; i < pts.size(); ++i) {
    pts[i] = Vec3(s.xyz[3 * i], s.xyz[3 * i + 1], s.xyz[3 * i + 2]);
    const Pose T_W_L = truePose(static_cast<double>(t + s.offset[i]) / kNsPerS) * kT_B_L;
    truth[i] = T_W_Lref.inverse() * (T_W_L * pts[i]);
  }
  double before = 0, after = 0;
  for (size_t i = 0; i < pts.size(); ++i) before = std::max(before, (pts[i] - truth[i]).norm());
  const BodyPoseAt at = [](sod_time_ns tt, Pose* T) {
    *T = truePose(static_cast<double>(tt) / kNsPerS);
    return true;
  };
  ASSERT_TRUE(deskewScan(pts, s.offset, t, kT_B_L, at, 10000000));
  for (size_t i = 0; i < pts.size(); ++i) after = std::max(after, (pts[i] - truth[i]).norm());
  EXPECT_GT(before, 0.05);  // 1 m/s and 0.3 rad/s over 100 ms skew the sweep by centimetres
  EXPECT_LT(after, 5e-4);   // interpolating 10 ms samples leaves sub-millimetre error
  const BodyPoseAt none = [](sod_time_ns, Pose*) { return false; };
  auto copy = pts;
  EXPECT_FALSE(deskewScan(copy, s.offset, t, kT_B_L, none, 10000000));
  EXPECT_EQ(copy, pts);
  EXPECT_THROW(deskewScan(copy, {}, t, kT_B_L, at, 10000000), std::invalid_argument);
}

// Self-body returns, interleaved with the sweep at firing times of their own, leave together
// with their times: the pipeline's result equals that of the sweep without them, bit for bit
// (the deskew after downsampling looks up each kept point's time by its index).
TEST(LidarOdometry, BodyBoxPointsLeaveWithTheirFiringTimes) {
  using namespace synthetic;  // NOLINT
  LidarParams params;
  params.min_range = 0.05;
  params.body_box_min = Vec3(0.0, -0.2, 0.2);  // around the sensor's mount (t_B_L below) [m]
  params.body_box_max = Vec3(0.3, 0.1, 0.4);
  const PosePredictor predict = [](sod_time_ns tt, PredictedPose* out) {
    out->T_W_B = truePose(static_cast<double>(tt) / kNsPerS);
    return true;
  };
  auto toScan = [](const Sweep& s, int64_t t) {
    ScanInput in;
    in.t = t;
    for (size_t i = 0; i < s.offset.size(); ++i)
      in.points.emplace_back(s.xyz[3 * i], s.xyz[3 * i + 1], s.xyz[3 * i + 2]);
    in.time_offset = s.offset;
    return in;
  };
  LidarOdometry clean(params, kT_B_L), with_body(params, kT_B_L);
  const Pose T_L_B = kT_B_L.inverse();
  size_t injected = 0;
  for (int k = 0; k < 2; ++k) {
    const int64_t t = 300000000 + k * 100000000;
    const ScanInput scan = toScan(makeSweep(t, 1.0), t);
    ScanInput dirty;
    dirty.t = t;
    for (size_t i = 0; i < scan.points.size(); ++i) {
      dirty.points.push_back(scan.points[i]);
      dirty.time_offset.push_back(scan.time_offset[i]);
      if (i % 50 == 0) {  // a body return inside the box, fired at another column's time
        const double a = static_cast<double>(i % 7) / 7.0;
        dirty.points.push_back(T_L_B * Vec3(0.05 + 0.2 * a, -0.15 + 0.2 * a, 0.25 + 0.1 * a));
        dirty.time_offset.push_back(static_cast<int64_t>((i * 7919) % 100000) * 1000);
        ++injected;
      }
    }
    const ScanOutput a = clean.process(scan, predict);
    const ScanOutput b = with_body.process(dirty, predict);
    EXPECT_EQ(b.points_filtered, a.points_filtered);
    EXPECT_EQ(b.points_downsampled, a.points_downsampled);
    ASSERT_EQ(a.has_factor, k == 1);
    ASSERT_EQ(b.has_factor, a.has_factor);
    EXPECT_TRUE(a.deskewed && b.deskewed);
    EXPECT_EQ(b.T_B0_B1.t, a.T_B0_B1.t);
    EXPECT_EQ(b.T_B0_B1.R, a.T_B0_B1.R);
    EXPECT_EQ(b.covariance, a.covariance);
  }
  EXPECT_GT(injected, 100u);
}

TEST(LidarOdometry, FiltersAndDownsamplingBounds) {
  std::vector<Vec3> pts = {
      {0.5, 0, 0}, {5, 0, 0}, {200, 0, 0}, {0.1, 0.1, 0.2}, {std::nan(""), 0, 0}};
  EXPECT_EQ(rangeFilter(pts, 1.0, 100.0).size(), 1u);
  const auto kept = bodyBoxFilter(pts, Pose{}, Vec3(-1, -1, -1), Vec3(1, 1, 1));
  EXPECT_EQ(kept.size(), 3u);  // the two points inside the body box are gone (NaN is not inside)
  std::vector<size_t> keep;
  EXPECT_EQ(bodyBoxFilter(pts, Pose{}, Vec3(-1, -1, -1), Vec3(1, 1, 1), &keep).size(), 3u);
  EXPECT_EQ(keep, (std::vector<size_t>{1, 2, 4}));
  EXPECT_EQ(bodyBoxFilter(pts, Pose{}, Vec3::Zero(), Vec3::Zero(), &keep).size(), pts.size());
  EXPECT_EQ(keep, (std::vector<size_t>{0, 1, 2, 3, 4}));  // an empty box keeps everything
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-10, 10);
  std::vector<Vec3> cloud(200000);
  for (auto& p : cloud) p = Vec3(u(rng), u(rng), u(rng));
  const auto ds = voxelDownsample(cloud, 1.0, 0);
  EXPECT_EQ(ds.size(), 8000u);  // every 1 m voxel of the 20 m cube is occupied
  EXPECT_EQ(voxelDownsample(cloud, 1.0, 3000).size(), 3000u);
  EXPECT_THROW(voxelDownsample(cloud, 0.0, 10), std::invalid_argument);
  // First point per voxel, in order of first occurrence (the hash table must not reorder).
  const std::vector<Vec3> few = {{0.1, 0.1, 0.1}, {5.2, 0, 0}, {0.2, 0.3, 0.4}, {-0.5, 0, 0}};
  const auto kept1 = voxelDownsample(few, 1.0, 0);
  ASSERT_EQ(kept1.size(), 3u);
  EXPECT_EQ(kept1[0], few[0]);
  EXPECT_EQ(kept1[1], few[1]);
  EXPECT_EQ(kept1[2], few[3]);
  // The registration subset: an even stride, in order, bounded.
  const auto sub = evenSubset(ds, 1500);
  ASSERT_EQ(sub.size(), 1500u);
  EXPECT_EQ(sub.front(), ds.front());
  EXPECT_EQ(sub[1], ds[5]);  // stride 8000 / 1500 = 5.33
  EXPECT_EQ(evenSubset(ds, 0).size(), ds.size());
  EXPECT_EQ(evenSubset(ds, 9000).size(), ds.size());
}

// The downsampling's hash table (grown from a small start) and the range filter with per-point
// times against plain references: std::map of voxel keys (first point per voxel, in order of first
// occurrence) and the index-list variant of rangeFilter.
TEST(LidarOdometry, DownsamplingAndTimedRangeFilterEqualReferences) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-60.0, 60.0), uz(-3.0, 12.0);
  std::vector<Vec3> cloud(30000);
  std::vector<int64_t> offsets(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    cloud[i] = Vec3(u(rng), u(rng), uz(rng));
    offsets[i] = static_cast<int64_t>(i) * 3300;  // [ns]
  }
  cloud[17] = Vec3(std::nan(""), 0, 0);
  cloud[18] = Vec3(0.2, 0.1, 0.0);  // inside min_range
  // Points on voxel faces and at negative coordinates: floor, not truncation.
  cloud[19] = Vec3(-0.3, 0.6, -0.9);
  cloud[20] = Vec3(-0.3000000001, 0.6, -0.9);
  // Beyond the packed key range (> 2^20 voxels from the origin): the ordered-set path.
  cloud[21] = Vec3(4.0e5, 1.0, 2.0);
  cloud[22] = Vec3(4.0e5 + 0.01, 1.0, 2.0);  // same voxel
  cloud[23] = Vec3(-4.0e6, 1.0, 2.0);
  for (double voxel : {0.3, 1.0}) {
    std::map<std::array<int64_t, 3>, int> seen;
    std::vector<Vec3> ref;
    for (const auto& p : cloud) {
      if (!p.allFinite()) continue;
      // The key the downsampling documents: floor(p * (1 / voxel)) per axis.
      const double inv = 1.0 / voxel;
      const std::array<int64_t, 3> k = {static_cast<int64_t>(std::floor(p.x() * inv)),
                                        static_cast<int64_t>(std::floor(p.y() * inv)),
                                        static_cast<int64_t>(std::floor(p.z() * inv))};
      if (seen.emplace(k, 0).second) ref.push_back(p);
    }
    EXPECT_EQ(voxelDownsample(cloud, voxel, 0), ref) << "voxel " << voxel;
    // The kept points' input indices (the pipeline looks up their firing times with them), also
    // through the even stride when max_points binds.
    for (size_t max_points : {size_t{0}, ref.size() / 3}) {
      std::vector<size_t> idx;
      const auto ds = voxelDownsample(cloud, voxel, max_points, &idx);
      ASSERT_EQ(idx.size(), ds.size()) << "voxel " << voxel << " max_points " << max_points;
      EXPECT_EQ(ds, evenSubset(ref, max_points));
      for (size_t i = 0; i < ds.size(); ++i) {
        EXPECT_EQ(cloud[idx[i]], ds[i]) << i;
        if (i > 0) {
          EXPECT_LT(idx[i - 1], idx[i]) << i;
        }
      }
    }
  }
  std::vector<size_t> keep;
  const auto a = rangeFilter(cloud, 1.0, 50.0, &keep);
  std::vector<int64_t> kept_offsets;
  const auto b = rangeFilter(cloud, offsets, 1.0, 50.0, &kept_offsets);
  EXPECT_EQ(a, b);
  ASSERT_EQ(kept_offsets.size(), keep.size());
  for (size_t i = 0; i < keep.size(); ++i) EXPECT_EQ(kept_offsets[i], offsets[keep[i]]);
  offsets.pop_back();
  EXPECT_THROW(rangeFilter(cloud, offsets, 1.0, 50.0, &kept_offsets), std::invalid_argument);
}

TEST(LidarOdometry, ParamsAreValidatedWithTheirJsonPath) {
  const LidarParams d = parseLidarParams("{}");
  EXPECT_DOUBLE_EQ(d.voxel_size, 0.3);
  const LidarParams p = parseLidarParams(
      R"({"voxel_size": 0.5, "max_registration_points": 800, "icp": {"max_iterations": 4,
          "reassociation_translation": 0.03, "reassociation_rotation": 0.004},
          "map": {"voxel_size": 3}})");
  EXPECT_DOUBLE_EQ(p.voxel_size, 0.5);
  EXPECT_EQ(p.max_registration_points, 800u);
  EXPECT_DOUBLE_EQ(p.icp.reassociation_translation, 0.03);
  EXPECT_DOUBLE_EQ(p.icp.reassociation_rotation, 0.004);
  EXPECT_EQ(p.icp.max_iterations, 4);
  EXPECT_DOUBLE_EQ(p.map.voxel_size, 3.0);
  EXPECT_EQ(d.factor, LidarFactor::kRelativePose);
  EXPECT_EQ(parseLidarParams(R"({"factor": "map_pose"})").factor, LidarFactor::kMapPose);
  auto message = [](const char* json) {
    try {
      parseLidarParams(json);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(R"({"voxl_size": 1})").rfind("params/voxl_size: unknown key", 0), 0u);
  EXPECT_EQ(message(R"({"degeneracy": {"foo": 1}})").rfind("params/degeneracy/foo: unknown key", 0),
            0u);
  EXPECT_NE(message(R"({"icp": {"max_iterations": "3"}})")
                .find("params/icp/max_iterations: expected an integer"),
            std::string::npos);
  EXPECT_NE(message(R"({"min_range": 5, "max_range": 2})").find("params/min_range"),
            std::string::npos);
  EXPECT_EQ(message(R"({"factor": "absolute"})")
                .rfind("params/factor: must be \"relative_pose\" or \"map_pose\"", 0),
            0u);
  EXPECT_NE(message("[1]").find("params: expected an object"), std::string::npos);
}

// Runs the align tool and returns its exit code; stdout+stderr into *output.
int runAlign(const std::string& args, std::string* output) {
  const std::string out =
      (std::filesystem::temp_directory_path() / "superodom_align_out.txt").string();
  const std::string cmd = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom-lidar-align " + args +
                          " > " + out + " 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream in(out);
  output->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  std::filesystem::remove(out);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(LidarAlignTool, RegistersTheRealPairAndFailsCleanlyOnBadInput) {
  const std::string data =
      std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data/small_gicp_scan_pair/";
  std::string out;
  ASSERT_EQ(
      runAlign(data + "source.ply " + data + "target.ply --init \"0.4 0.1 0 0 0 0.01\"", &out), 0)
      << out;
  std::istringstream in(out.substr(out.find('\n') + 1));
  Eigen::Matrix4d M;
  for (int i = 0; i < 16; ++i) in >> M(i / 4, i % 4);
  EXPECT_NEAR(M(0, 3), 0.4889, 0.05) << out;
  EXPECT_NEAR(M(1, 3), 0.1212, 0.05) << out;
  EXPECT_NE(out.find("# degenerate directions: none"), std::string::npos) << out;

  EXPECT_EQ(runAlign(data + "missing.ply " + data + "target.ply", &out), 1);
  EXPECT_NE(out.find("no such file"), std::string::npos) << out;
  const std::string empty =
      (std::filesystem::temp_directory_path() / "superodom_empty.pcd").string();
  {
    std::ofstream e(empty);
    e << "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
         "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n";
  }
  EXPECT_EQ(runAlign(empty + " " + data + "target.ply", &out), 1);
  EXPECT_NE(out.find("superodom-lidar-align:"), std::string::npos) << out;
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;  // one clear message
  std::filesystem::remove(empty);
  EXPECT_EQ(runAlign(data + "source.ply " + data + "target.ply --init \"1 2\"", &out), 1);
  EXPECT_NE(out.find("--init"), std::string::npos) << out;
}

}  // namespace
}  // namespace lidar
}  // namespace superodom
