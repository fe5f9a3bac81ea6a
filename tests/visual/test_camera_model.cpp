// Camera models: project/unproject round trips and analytic Jacobians against central
// differences, for pinhole-radtan (EuRoC cam0 calibration) and equidistant fisheye.
#include <gtest/gtest.h>

#include <random>

#include "camera_model.h"

namespace superodom::visual {
namespace {

CameraParams euroc() {
  CameraParams p;
  p.width = 752;
  p.height = 480;
  p.fx = 458.654;
  p.fy = 457.296;
  p.cx = 367.215;
  p.cy = 248.375;
  p.distortion = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};
  return p;
}

CameraParams fisheye() {
  // A T265-like equidistant calibration (848x800, ~163 deg field of view).
  CameraParams p;
  p.model = CameraParams::Model::kEquidistant;
  p.width = 848;
  p.height = 800;
  p.fx = 286.18;
  p.fy = 286.39;
  p.cx = 416.94;
  p.cy = 403.76;
  p.distortion = {-0.0087, 0.0441, -0.0416, 0.0077};
  return p;
}

void checkModel(const CameraParams& params, double max_angle) {
  const CameraModel cam(params);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ang(-max_angle, max_angle), depth(0.5, 20.0);
  int projected = 0;
  for (int i = 0; i < 500; ++i) {
    const double ax = ang(rng), ay = ang(rng);
    const Eigen::Vector3d dir(std::tan(ax), std::tan(ay), 1.0);
    const Eigen::Vector3d p_C = dir.normalized() * depth(rng);
    Eigen::Vector2d uv;
    Eigen::Matrix<double, 2, 3> J;
    ASSERT_TRUE(cam.project(p_C, &uv, &J));
    if (!cam.inImage(uv)) continue;
    ++projected;
    // Round trip: pixel -> bearing equals the direction of the point.
    Eigen::Vector3d b;
    ASSERT_TRUE(cam.unproject(uv, &b));
    EXPECT_LT((b - p_C.normalized()).norm(), 1e-9);
    // Jacobian d uv / d p_C vs central differences.
    for (int k = 0; k < 3; ++k) {
      const double h = 1e-6;
      Eigen::Vector3d a = p_C, c = p_C;
      a(k) += h;
      c(k) -= h;
      Eigen::Vector2d ua, uc;
      ASSERT_TRUE(cam.project(a, &ua));
      ASSERT_TRUE(cam.project(c, &uc));
      const Eigen::Vector2d num = (ua - uc) / (2 * h);
      EXPECT_LT((num - J.col(k)).norm(), 1e-5 * std::max(1.0, num.norm())) << "column " << k;
    }
    // Distortion Jacobian.
    const Eigen::Vector2d m(p_C.x() / p_C.z(), p_C.y() / p_C.z());
    Eigen::Matrix2d Jd;
    cam.distort(m, &Jd);
    for (int k = 0; k < 2; ++k) {
      const double h = 1e-7;
      Eigen::Vector2d a = m, c = m;
      a(k) += h;
      c(k) -= h;
      const Eigen::Vector2d num = (cam.distort(a) - cam.distort(c)) / (2 * h);
      EXPECT_LT((num - Jd.col(k)).norm(), 1e-6);
    }
  }
  EXPECT_GT(projected, 100);
}

TEST(CameraModel, PinholeRadtanRoundTripAndJacobians) { checkModel(euroc(), 0.6); }

TEST(CameraModel, EquidistantRoundTripAndJacobians) { checkModel(fisheye(), 1.2); }

TEST(CameraModel, FisheyeBendsWideRaysIntoTheImage) {
  // A ray 70 deg off-axis lands inside the fisheye image but far outside a pinhole's.
  const CameraModel cam(fisheye());
  const Eigen::Vector3d p(std::tan(70.0 * M_PI / 180), 0, 1);
  Eigen::Vector2d uv;
  ASSERT_TRUE(cam.project(p, &uv));
  EXPECT_TRUE(cam.inImage(uv));
  // Equidistant: radius ~ f * theta (distortion small): 286 * 1.22 = 350 px.
  EXPECT_NEAR(uv.x() - fisheye().cx, 286.18 * 70.0 * M_PI / 180, 15.0);
}

TEST(CameraModel, RejectsBadInput) {
  CameraParams p = euroc();
  p.fx = 0;
  EXPECT_THROW(CameraModel{p}, std::invalid_argument);
  p = euroc();
  p.width = -1;
  EXPECT_THROW(CameraModel{p}, std::invalid_argument);
  const CameraModel cam(euroc());
  Eigen::Vector2d uv;
  EXPECT_FALSE(cam.project(Eigen::Vector3d(0, 0, -1), &uv));
  EXPECT_THROW(cameraModelFromName("kannala"), std::invalid_argument);
}

}  // namespace
}  // namespace superodom::visual
