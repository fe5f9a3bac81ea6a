#include "core/io/trajectory_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {
void writeText(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }

template <typename Fn>
std::string errorOf(Fn fn) {
  try {
    fn();
  } catch (const TrajectoryFormatError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(TimeText, SecondsToNanosecondsIsExact) {
  EXPECT_EQ(parseSecondsToNs("1403715273.262142976"), 1403715273262142976LL);
  EXPECT_EQ(parseSecondsToNs("1.403715278862139940e+09"), 1403715278862139940LL);
  EXPECT_EQ(parseSecondsToNs("0.1"), 100000000LL);
  EXPECT_EQ(parseSecondsToNs("-1.5"), -1500000000LL);
  EXPECT_THROW(parseSecondsToNs("12a"), std::invalid_argument);
  EXPECT_EQ(formatNsAsSeconds(1403715273262142976LL), "1403715273.262142976");
  EXPECT_EQ(formatNsAsSeconds(-1500000000LL), "-1.500000000");
  EXPECT_EQ(formatNsAsSeconds(5), "0.000000005");
}

TEST(TumTrajectory, RoundTripIsExactInTimeAndNineDigitsInPose) {
  const auto dir = test::scratchDir("tum_rt");
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-100, 100);
  std::vector<StampedPose> poses;
  for (int i = 0; i < 200; ++i) {
    StampedPose sp;
    sp.t = 1432235498000000000LL + i * 33333333LL + (i % 7);
    sp.p = {u(rng), u(rng), u(rng)};
    sp.q = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized();
    poses.push_back(sp);
  }
  const std::string path = (dir / "traj.tum").string();
  writeTumTrajectory(path, poses);
  const auto back = readTumTrajectory(path);
  ASSERT_EQ(back.size(), poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(back[i].t, poses[i].t);
    EXPECT_LT((back[i].p - poses[i].p).norm(), 2e-9);
    EXPECT_LT(back[i].q.angularDistance(poses[i].q), 1e-8);
  }
}

TEST(TumTrajectory, ReadsRealFileWithComments) {
  const auto gt = readTumTrajectory(test::dataDir() + "/openvins_euroc_groundtruth/V1_01_easy.txt");
  ASSERT_EQ(gt.size(), 2895u);  // README: 2895 rows
  EXPECT_EQ(gt.front().t, 1403715273262140000LL);
  EXPECT_NEAR(gt.front().p.x(), 0.878895, 1e-12);
  EXPECT_NEAR(gt.front().q.w(), 0.069433, 1e-5);
  EXPECT_NEAR(gt.front().q.x(), -0.824237, 1e-5);
}

TEST(TumTrajectory, MalformedLinesNameFileAndLine) {
  const auto dir = test::scratchDir("tum_bad");
  const fs::path p = dir / "bad.txt";
  writeText(p, "# header\n1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n");
  EXPECT_NE(errorOf([&] { readTumTrajectory(p.string()); }).find("bad.txt:3: expected 8 values"),
            std::string::npos);
  writeText(p, "1.0 0 0 x 0 0 0 1\n");
  EXPECT_NE(errorOf([&] { readTumTrajectory(p.string()); }).find("bad.txt:1: not a finite"),
            std::string::npos);
  writeText(p, "1.0 0 0 0 0 0 0 0\n");
  EXPECT_NE(errorOf([&] { readTumTrajectory(p.string()); }).find("zero quaternion"),
            std::string::npos);
  writeText(p, "# only comments\n");
  EXPECT_NE(errorOf([&] { readTumTrajectory(p.string()); }).find("no poses"), std::string::npos);
  EXPECT_NE(errorOf([&] { readTumTrajectory((dir / "missing.txt").string()); }).find("cannot open"),
            std::string::npos);
}

TEST(KittiTrajectory, ReadsRealFilesWithAndWithoutTimes) {
  const std::string d = test::dataDir() + "/evo_test_data/";
  const auto gt = readKittiTrajectory(d + "KITTI_00_gt.txt", d + "KITTI_00_gt_times.txt");
  ASSERT_EQ(gt.size(), 4541u);
  EXPECT_EQ(gt[1].t, 103735900LL);  // 1.037359e-01 s
  EXPECT_NEAR(gt[1].p.z(), 0.8586941, 1e-12);
  EXPECT_NEAR(gt[1].p.x(), -0.04690294, 1e-12);
  const auto est = readKittiTrajectory(d + "KITTI_00_ORB.txt");
  ASSERT_EQ(est.size(), 4541u);
  EXPECT_EQ(est[10].t, 1000000000LL);  // index * 0.1 s
  // The rotation is the file's matrix projected on SO(3).
  const Eigen::Matrix3d R = est[1].q.toRotationMatrix();
  EXPECT_NEAR(R(0, 1), -0.002448883, 1e-6);
  EXPECT_NEAR(R(2, 1), 0.002202029, 1e-6);
}

TEST(KittiTrajectory, TimesCountMismatchIsAnError) {
  const auto dir = test::scratchDir("kitti_bad");
  writeText(dir / "p.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n");
  writeText(dir / "t.txt", "0.0\n");
  EXPECT_NE(errorOf([&] {
              readKittiTrajectory((dir / "p.txt").string(), (dir / "t.txt").string());
            }).find("1 times for 2 poses"),
            std::string::npos);
  writeText(dir / "p.txt", "1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_NE(errorOf([&] { readKittiTrajectory((dir / "p.txt").string()); }).find("p.txt:1:"),
            std::string::npos);
}

TEST(EurocGroundTruth, ReadsAslAndOpenVinsLayouts) {
  const auto asl = readEurocGroundTruth(test::dataDir() + "/evo_test_data/V102_groundtruth.csv");
  EXPECT_EQ(asl.front().t, 1403715524907143168LL);
  EXPECT_NEAR(asl.front().p.y(), 1.996773, 1e-12);
  EXPECT_NEAR(asl.front().q.w(), 0.161996, 1e-5);
  EXPECT_NEAR(asl.front().q.z(), 0.554528, 1e-5);
  const auto ov =
      readEurocGroundTruth(test::dataDir() + "/openvins_euroc_groundtruth/V1_01_easy.csv");
  const auto tum =
      readTumTrajectory(test::dataDir() + "/openvins_euroc_groundtruth/V1_01_easy.txt");
  ASSERT_EQ(ov.size(), tum.size());
  for (size_t i = 0; i < ov.size(); i += 97) {
    EXPECT_NEAR(static_cast<double>(ov[i].t - tum[i].t), 0.0, 1e4);  // TUM has 10 us stamps
    EXPECT_LT((ov[i].p - tum[i].p).norm(), 1e-5);
    EXPECT_LT(ov[i].q.angularDistance(tum[i].q), 1e-4);
  }
}

TEST(EurocGroundTruth, NonIntegerStampIsAnError) {
  const auto dir = test::scratchDir("euroc_bad");
  writeText(dir / "gt.csv", "#t,px\n1.5,0,0,0,1,0,0,0\n");
  EXPECT_NE(errorOf([&] {
              readEurocGroundTruth((dir / "gt.csv").string());
            }).find("gt.csv:2: timestamp is not an integer"),
            std::string::npos);
  EXPECT_THROW(readTrajectory((dir / "gt.csv").string(), "bogus"), TrajectoryFormatError);
}
