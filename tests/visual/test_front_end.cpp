// Front end on the real EuRoC V1_01 slice: tracks persist across frames, corners are spread
// over the image, RANSAC removes injected outliers, stereo depth is plausible.
#include <gtest/gtest.h>

#include <map>
#include <opencv2/imgproc.hpp>

#include "euroc_slice.h"
#include "feature_tracker.h"

namespace superodom::visual {
namespace {

using test::loadEurocCamera;
using test::loadEurocImageList;
using test::loadGray;

TEST(FrontEnd, TracksPersistOnEuroc) {
  const auto c0 = loadEurocCamera(0);
  const CameraModel cam(c0.params);
  FeatureTracker tracker(FrontEndParams{}, cam);
  const auto images = loadEurocImageList(0);
  ASSERT_EQ(images.size(), 40u);
  std::map<uint64_t, int> first_seen;
  int total_outliers = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const auto& feats = tracker.track(loadGray(images[i].file));
    total_outliers += tracker.stats().ransac_outliers;
    if (i == 0) {
      EXPECT_GE(feats.size(), 100u);
      // Even spread: every quarter of the image holds at least 10% of the corners.
      int q[4] = {0, 0, 0, 0};
      for (const auto& f : feats) q[(f.px.x() > 376 ? 1 : 0) + (f.px.y() > 240 ? 2 : 0)]++;
      for (int k : q) EXPECT_GE(k, static_cast<int>(feats.size() / 10));
    } else {
      // The platform hovers: nearly every corner is tracked to the next frame.
      EXPECT_GE(tracker.stats().tracked, 100) << "frame " << i;
    }
    for (const auto& f : feats) first_seen.emplace(f.id, static_cast<int>(i));
  }
  int alive_from_start = 0;
  for (const auto& f : tracker.features())
    if (first_seen[f.id] == 0) {
      ++alive_from_start;
      EXPECT_EQ(f.age, 40);
    }
  EXPECT_GE(alive_from_start, 50) << "corners of frame 0 tracked through all 40 frames";
  EXPECT_LT(total_outliers, 200);
}

TEST(FrontEnd, RansacRemovesInjectedOutliers) {
  const auto c0 = loadEurocCamera(0);
  const CameraModel cam(c0.params);
  FeatureTracker tracker(FrontEndParams{}, cam);
  const auto images = loadEurocImageList(0);
  tracker.track(loadGray(images[0].file));
  // Frame 1 with a patch of frame 0 pasted where it does not belong: the corners inside it
  // stay put while the rest moves (shift the whole frame by 6 px to make real motion).
  cv::Mat img1 = loadGray(images[1].file), shifted;
  const cv::Mat M = (cv::Mat_<double>(2, 3) << 1, 0, 6, 0, 1, 4);
  cv::warpAffine(img1, shifted, M, img1.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  // The copied patch moves across the epipolar lines of the global shift (6, 4) -> (-6, 9) is
  // about 11 px off them: its corners are outliers of the epipolar geometry.
  cv::Mat patch = loadGray(images[0].file)(cv::Rect(300, 150, 160, 160)).clone();
  cv::Mat moved;
  const cv::Mat M2 = (cv::Mat_<double>(2, 3) << 1, 0, -6, 0, 1, 9);
  cv::warpAffine(patch, moved, M2, patch.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  moved.copyTo(shifted(cv::Rect(300, 150, 160, 160)));
  const size_t before = tracker.features().size();
  tracker.track(shifted);
  EXPECT_GE(tracker.stats().ransac_outliers, 3);
  EXPECT_LT(tracker.stats().tracked, static_cast<int>(before));
  // No surviving track lies inside the patch with the wrong motion.
  for (const auto& f : tracker.features())
    if (f.age == 2 && f.px.x() > 315 && f.px.x() < 445 && f.px.y() > 165 && f.px.y() < 295)
      ADD_FAILURE() << "outlier track kept at " << f.px.transpose();
}

TEST(FrontEnd, StereoDepthIsPlausible) {
  const auto c0 = loadEurocCamera(0), c1 = loadEurocCamera(1);
  const CameraModel cam0(c0.params), cam1(c1.params);
  FeatureTracker tracker(FrontEndParams{}, cam0);
  tracker.track(loadGray(loadEurocImageList(0)[0].file));
  tracker.matchStereo(loadGray(loadEurocImageList(1)[0].file), cam1, c0.T_B_C.inverse() * c1.T_B_C);
  EXPECT_GE(tracker.stats().stereo_matched, 40);
  // Vicon room V1: walls and objects between ~1 and ~8 m away.
  int plausible = 0;
  for (const auto& f : tracker.features())
    if (f.has_stereo && f.stereo_depth > 0.8 && f.stereo_depth < 10.0) ++plausible;
  EXPECT_GE(plausible, tracker.stats().stereo_matched * 9 / 10);
}

TEST(FrontEnd, NoCornersOnBlackOrNoisyUniformImages) {
  const auto c0 = loadEurocCamera(0);
  const CameraModel cam(c0.params);
  FeatureTracker tracker(FrontEndParams{}, cam);
  cv::Mat black(480, 752, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(tracker.track(black).size(), 0u);
  cv::Mat white(480, 752, CV_8UC1);
  cv::RNG rng(3);
  rng.fill(white, cv::RNG::NORMAL, 200, 1.5);  // a white wall with sensor noise
  EXPECT_LE(tracker.track(white).size(), 5u);
  EXPECT_THROW(tracker.track(cv::Mat(10, 10, CV_8UC1)), std::invalid_argument);
}

}  // namespace
}  // namespace superodom::visual
