// Real EuRoC V1_01 accuracy: the VIO over the 40 stereo frames with the real IMU preintegrated
// (ground-truth biases) and a noisy ground-truth prior; the chained relative poses are compared
// with the ground-truth relative motion over the slice.
#include <gtest/gtest.h>

#include <superodom/plugin.hpp>

#include "vio_fake_host.h"
#include "visual_odometry.h"

namespace superodom::visual {
namespace {

TEST(VioEuroc, ChainedRelativePosesMatchGroundTruth) {
  test::VioFakeHost fh;
  fh.loadEuroc();
  Host host(&fh.api);
  VisualOdometry vo(host, parseVisualParams(test::eurocParams()));
  const auto L = test::loadEurocImageList(0), R = test::loadEurocImageList(1);
  for (size_t i = 0; i < L.size(); ++i) {
    const cv::Mat l = test::loadGray(L[i].file), r = test::loadGray(R[i].file);
    vo.onImage("cam0", test::makeFrame(L[i].t, l, &r));
  }
  ASSERT_GE(fh.factors.size(), 5u);
  EXPECT_TRUE(fh.rejections.empty());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (size_t k = 0; k < fh.factors.size(); ++k) {
    const auto& f = fh.factors[k];
    if (k > 0) {
      EXPECT_EQ(f.t0, fh.factors[k - 1].t1) << "factors chain keyframe to keyframe";
    }
    Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
    D.linear() = quatFromXyzw(f.rotation).toRotationMatrix();
    D.translation() = Eigen::Vector3d(f.translation[0], f.translation[1], f.translation[2]);
    T = T * D;
  }
  const auto* g0 = fh.gtAt(fh.factors.front().t0);
  const auto* g1 = fh.gtAt(fh.factors.back().t1);
  ASSERT_TRUE(g0 && g1);
  Eigen::Isometry3d G0 = Eigen::Translation3d(g0->p_W) * g0->q_WB;
  Eigen::Isometry3d G1 = Eigen::Translation3d(g1->p_W) * g1->q_WB;
  const Eigen::Isometry3d Gr = G0.inverse() * G1;
  const double e_t = (T.translation() - Gr.translation()).norm();
  const double e_r = Eigen::AngleAxisd(Gr.linear().transpose() * T.linear()).angle() * 180 / M_PI;
  std::printf(
      "EuRoC V1_01 slice: %zu factors over %.2f s, translation error %.4f m, rotation "
      "error %.3f deg, last reprojection rms %.2f px\n",
      fh.factors.size(), (g1->t - g0->t) * 1e-9, e_t, e_r, vo.counters().last_reprojection_rms_px);
  EXPECT_LT(e_t, 0.02);
  EXPECT_LT(e_r, 0.5);
  EXPECT_EQ(vo.health(), SOD_HEALTH_OK);
}

}  // namespace
}  // namespace superodom::visual
