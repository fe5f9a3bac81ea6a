// Camera: projection model round trip, and the image statistics that make each scenario what it
// is (textured courtyard, near-black dark room, featureless white wall, hazy dust).
#include <gtest/gtest.h>

#include "core/sim/scenario.h"
#include "core/sim/sensors.h"

using namespace superodom::sim;

namespace {

struct Stats {
  double mean = 0, stddev = 0, grad = 0;  // grad: mean |horizontal difference| [DN]
};

Stats imageStats(const superodom::ImageData& im) {
  Stats s;
  double sum = 0, sum2 = 0, g = 0;
  const size_t n = im.data.size();
  for (size_t i = 0; i < n; ++i) {
    sum += im.data[i];
    sum2 += double(im.data[i]) * im.data[i];
  }
  for (uint32_t v = 0; v < im.height; ++v) {
    for (uint32_t u = 0; u + 1 < im.width; ++u) {
      g += std::abs(int(im.data[v * im.stride + u + 1]) - int(im.data[v * im.stride + u]));
    }
  }
  s.mean = sum / n;
  s.stddev = std::sqrt(std::max(0.0, sum2 / n - s.mean * s.mean));
  s.grad = g / (im.height * (im.width - 1));
  return s;
}

Stats renderScenario(const std::string& name, double t, CameraParams* params = nullptr) {
  const Scenario s = makeScenario(name);
  const Trajectory traj = makeScenarioTrajectory(s, s.default_motion, 20.0);
  CameraParams p = params ? *params : s.rig.camera;
  if (params) p.T_B_C = s.rig.camera.T_B_C;
  CameraModel cam(p, 1);
  const auto m = cam.frame(traj, s.world, s.env, t);
  EXPECT_EQ(m.images.size(), 1u);
  EXPECT_EQ(m.images[0].width, static_cast<uint32_t>(p.width));
  return imageStats(m.images[0]);
}

}  // namespace

TEST(Camera, PinholeAndFisheyeRaysRoundTrip) {
  CameraParams p;
  CameraModel pin(p, 1);
  Eigen::Vector3d r;
  ASSERT_TRUE(pin.pixelRay(100.0, 50.0, r));
  EXPECT_NEAR(p.fx * r.x() / r.z() + p.cx, 100.0, 1e-9);
  EXPECT_NEAR(p.fy * r.y() / r.z() + p.cy, 50.0, 1e-9);
  p.model = CameraParams::Model::kFisheyeEquidistant;
  p.fx = p.fy = 260;
  CameraModel fish(p, 1);
  ASSERT_TRUE(fish.pixelRay(600.0, 300.0, r));
  EXPECT_NEAR(r.norm(), 1.0, 1e-12);
  // Equidistant: pixel radius = f * angle from the optical axis.
  const double theta = std::acos(r.z());
  EXPECT_NEAR(std::hypot(600.0 - p.cx, 300.0 - p.cy), 260.0 * theta, 1e-9);
  EXPECT_FALSE(fish.pixelRay(0.0, 0.0, r));  // corner beyond the 89 deg image circle
}

TEST(Camera, CourtyardIsTexturedAndWellExposed) {
  const Stats s = renderScenario("courtyard", 1.0);
  EXPECT_GT(s.mean, 60.0);
  EXPECT_LT(s.mean, 200.0);
  EXPECT_GT(s.stddev, 25.0);
  EXPECT_GT(s.grad, 6.0);
}

TEST(Camera, DarkRoomIsNearBlack) {
  const Stats s = renderScenario("dark_room", 1.0);
  EXPECT_LT(s.mean, 12.0);
  EXPECT_LT(s.grad, 4.0);
}

TEST(Camera, WhiteWallFillsTheViewWithoutTexture) {
  const Stats s = renderScenario("white_wall", 1.0);
  EXPECT_GT(s.mean, 100.0);  // bright, not dark
  EXPECT_LT(s.stddev, 5.0);  // only sensor noise
  // ...while the same walk in the courtyard-like texture of the other walls is not flat: look
  // the other way (turn the camera 180 deg about the body z axis).
  const Scenario sc = makeScenario("white_wall");
  const Trajectory traj = makeScenarioTrajectory(sc, "walk", 20.0);
  CameraParams p = sc.rig.camera;
  p.T_B_C.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ())) * p.T_B_C.rotation;
  CameraModel back(p, 1);
  EXPECT_GT(imageStats(back.frame(traj, sc.world, sc.env, 1.0).images[0]).stddev, 10.0);
}

TEST(Camera, DustHazeLowersContrast) {
  const Scenario s = makeScenario("dust");
  const Trajectory traj = makeScenarioTrajectory(s, "uav", 20.0);
  CameraModel hazy(s.rig.camera, 1);
  Environment clear = s.env;
  clear.haze_extinction = 0.0;
  const Stats h = imageStats(hazy.frame(traj, s.world, s.env, 8.0).images[0]);
  CameraModel clr(s.rig.camera, 1);
  const Stats c = imageStats(clr.frame(traj, s.world, clear, 8.0).images[0]);
  EXPECT_LT(h.grad, 0.8 * c.grad);
}

TEST(Camera, RenderingIsDeterministicAcrossThreadCounts) {
  const Scenario s = makeScenario("courtyard");
  const Trajectory traj = makeScenarioTrajectory(s, "walk", 20.0);
  CameraParams p1 = s.rig.camera, p2 = s.rig.camera;
  p1.render_threads = 1;
  p2.render_threads = 2;
  CameraModel a(p1, 4), b(p2, 4);
  EXPECT_EQ(a.frame(traj, s.world, s.env, 7.0).images[0].data,
            b.frame(traj, s.world, s.env, 7.0).images[0].data);
}
