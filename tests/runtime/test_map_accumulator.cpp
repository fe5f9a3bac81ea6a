// map.pcd: body-frame scans are placed with the final keyframe poses (exactly at a keyframe,
// interpolated between two), world-frame scans as they are, one centroid per voxel.
#include "core/runtime/map_accumulator.h"

#include <gtest/gtest.h>

#include <sstream>

namespace superodom {
namespace {

KeyframeRecord keyframe(sod_time_ns t, const Eigen::Vector3d& p, double yaw) {
  KeyframeRecord k;
  k.state.t = t;
  k.state.p_W = p;
  k.state.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  k.covariance.setIdentity();
  return k;
}

ProductRecord scan(sod_time_ns t, const std::string& frame, std::vector<float> xyz) {
  ProductRecord p;
  p.plugin = "lio";
  p.name = "registered_scan";
  p.frame = frame;
  p.t = t;
  p.xyz = std::move(xyz);
  return p;
}

// The points of the PCD text, as (x, y, z).
std::vector<Eigen::Vector3d> points(const std::string& pcd) {
  std::vector<Eigen::Vector3d> out;
  std::stringstream ss(pcd);
  std::string line;
  bool data = false;
  while (std::getline(ss, line)) {
    if (data) {
      std::stringstream ls(line);
      Eigen::Vector3d p;
      double intensity;
      ls >> p.x() >> p.y() >> p.z() >> intensity;
      out.push_back(p);
    }
    if (line == "DATA ascii") data = true;
  }
  return out;
}

TEST(MapAccumulator, BodyScanWaitsForItsKeyframeAndTakesItsPose) {
  MapAccumulator map(0.1);
  map.add(scan(1'000'000'000, "B", {1.0f, 0.0f, 0.0f}));
  EXPECT_EQ(map.size(), 0u);  // no keyframe yet
  map.addKeyframe(keyframe(1'000'000'000, {10, 0, 0}, M_PI / 2));
  ASSERT_EQ(map.size(), 1u);
  const auto pts = points(map.pcd());
  ASSERT_EQ(pts.size(), 1u);
  // p_W = R_W_B p_B + t_W_B: the body x axis points along W's y after a quarter turn.
  EXPECT_NEAR(pts[0].x(), 10.0, 1e-4);
  EXPECT_NEAR(pts[0].y(), 1.0, 1e-4);
  EXPECT_NEAR(pts[0].z(), 0.0, 1e-4);
  EXPECT_EQ(map.scansUnplaced(), 0u);
}

TEST(MapAccumulator, ScanBetweenTwoKeyframesIsInterpolated) {
  MapAccumulator map(0.01);
  map.addKeyframe(keyframe(0, {0, 0, 0}, 0.0));
  map.add(scan(250'000'000, "B", {0.0f, 0.0f, 0.0f}));
  EXPECT_EQ(map.size(), 0u);  // after the newest keyframe: waits
  map.addKeyframe(keyframe(1'000'000'000, {4, 0, 0}, 0.0));
  const auto pts = points(map.pcd());
  ASSERT_EQ(pts.size(), 1u);
  EXPECT_NEAR(pts[0].x(), 1.0, 1e-3);  // a quarter of the way
}

TEST(MapAccumulator, WorldScansGoInDirectlyAndVoxelsKeepTheCentroid) {
  MapAccumulator map(1.0);
  map.add(scan(0, "W", {0.2f, 0.2f, 0.2f, 0.4f, 0.4f, 0.4f, 5.5f, 0.5f, 0.5f}));
  ASSERT_EQ(map.size(), 2u);
  const auto pts = points(map.pcd());
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_NEAR(pts[0].x(), 0.3, 1e-4);  // the two points of voxel (0,0,0)
  EXPECT_NEAR(pts[1].x(), 5.5, 1e-4);
  EXPECT_EQ(map.scans(), 1u);
}

TEST(MapAccumulator, ScansNoKeyframeBracketsAreCountedNotPlaced) {
  MapAccumulator map(0.1);
  map.addKeyframe(keyframe(1'000'000'000, {0, 0, 0}, 0.0));
  map.addKeyframe(keyframe(2'000'000'000, {1, 0, 0}, 0.0));
  map.add(scan(500'000'000, "B", {0.0f, 0.0f, 0.0f}));  // before both
  map.add(scan(0, "X", {0.0f, 0.0f, 0.0f}));            // unknown frame: ignored
  EXPECT_EQ(map.size(), 0u);
  EXPECT_EQ(map.scansUnplaced(), 1u);
  const std::string pcd = map.pcd();
  EXPECT_NE(pcd.find("POINTS 0\n"), std::string::npos);
  EXPECT_NE(pcd.find("FIELDS x y z intensity\n"), std::string::npos);
}

}  // namespace
}  // namespace superodom
