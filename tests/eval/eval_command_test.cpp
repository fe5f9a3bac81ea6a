// runEval on the evo test data: reproduces evo's published APE results, and checks output,
// plots and error handling.
#include "core/eval/eval_command.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/eval/trajectory_plot.h"
#include "core/io/trajectory_io.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {

std::string dataDir() { return std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data"; }

fs::path scratch(const std::string& name) {
  const fs::path d = fs::path(SUPERODOM_BINARY_DIR) / "test_scratch" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

nlohmann::json evalJson(EvalOptions o) {
  o.json = true;
  std::ostringstream out, err;
  const int rc = runEval(o, out, err);
  EXPECT_EQ(rc, 0) << err.str();
  if (rc != 0) return {};
  const auto j = nlohmann::json::parse(out.str());
  // Printed so that the agreement with the published numbers is visible in the test log.
  std::cout << "[ reference ] " << fs::path(o.est).filename().string() << " align " << o.align
            << ": matched " << j["matched"] << ", ATE rmse " << j["ate"]["translation_m"]["rmse"]
            << " mean " << j["ate"]["translation_m"]["mean"] << " max "
            << j["ate"]["translation_m"]["max"] << " m, rot rmse "
            << j["ate"]["rotation_deg"]["rmse"] << " deg\n";
  return j;
}

}  // namespace

// evo doc/performance.md: `evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt --align`
// gives rmse 0.008119 m, mean 0.007492 m, max 0.024300 m.
TEST(EvalEvoReference, Fr2DeskOrbSe3MatchesEvo) {
  EvalOptions o;
  o.gt = dataDir() + "/evo_test_data/fr2_desk_groundtruth.txt";
  o.est = dataDir() + "/evo_test_data/fr2_desk_ORB.txt";
  const auto j = evalJson(o);
  const auto& t = j["ate"]["translation_m"];
  EXPECT_NEAR(t["rmse"].get<double>(), 0.008119, 5e-7);
  EXPECT_NEAR(t["mean"].get<double>(), 0.007492, 5e-7);
  EXPECT_NEAR(t["max"].get<double>(), 0.024300, 5e-7);
}

// evo's saved KITTI 00 ORB APE with SE(3) Umeyama: rmse 1.30345, mean 1.15700, max 3.58795 m.
TEST(EvalEvoReference, Kitti00OrbSe3MatchesEvo) {
  EvalOptions o;
  o.format = "kitti";
  o.gt = dataDir() + "/evo_test_data/KITTI_00_gt.txt";
  o.est = dataDir() + "/evo_test_data/KITTI_00_ORB.txt";
  o.rpe_delta = 100;
  const auto j = evalJson(o);
  EXPECT_EQ(j["matched"].get<int>(), 4541);
  const auto& t = j["ate"]["translation_m"];
  EXPECT_NEAR(t["rmse"].get<double>(), 1.30345, 5e-6);
  EXPECT_NEAR(t["mean"].get<double>(), 1.15700, 5e-6);
  EXPECT_NEAR(t["max"].get<double>(), 3.58795, 5e-6);
}

void expectRelNear(double got, double want, double rel, const char* what) {
  EXPECT_NEAR(got, want, rel * std::abs(want)) << what;
}

// evo's own saved result of `evo_rpe kitti KITTI_00_gt.txt KITTI_00_ORB.txt -d 10 -u m` (RPE w.r.t.
// translation part, delta 10 m, consecutive pairs, not aligned): evo repository, commit
// 26d0953d4da0f0cb56f90ba6269a15e72f69d3ad, test/data/res_files/orb_rpe.zip, stats.json.
// superodom must agree to 1e-6 relative; with its default SE(3) alignment too (a rigid motion
// of the estimate changes neither its relative poses nor its path lengths).
TEST(EvalEvoReference, Kitti00OrbRpe10mMatchesEvoSavedResult) {
  for (const std::string align : {"none", "se3"}) {
    EvalOptions o;
    o.format = "kitti";
    o.gt = dataDir() + "/evo_test_data/KITTI_00_gt.txt";
    o.est = dataDir() + "/evo_test_data/KITTI_00_ORB.txt";
    o.align = align;
    o.rpe_delta = 10;
    o.rpe_unit = "m";
    const auto j = evalJson(o);
    const auto& t = j["rpe"]["translation_m"];
    std::cout << "[ reference ] KITTI 00 ORB RPE 10 m align " << align << ": pairs "
              << j["rpe"]["pairs"] << ", rmse " << t["rmse"] << " (evo 0.22626134329310163)\n";
    EXPECT_EQ(j["rpe"]["pairs"].get<int>(), 353);
    expectRelNear(t["rmse"].get<double>(), 0.22626134329310163, 1e-6, "rmse");
    expectRelNear(t["mean"].get<double>(), 0.16901737200653275, 1e-6, "mean");
    expectRelNear(t["median"].get<double>(), 0.13848432516645606, 1e-6, "median");
    expectRelNear(t["std"].get<double>(), 0.1504238127053164, 1e-6, "std");
    expectRelNear(t["min"].get<double>(), 0.025322719660754993, 1e-6, "min");
    expectRelNear(t["max"].get<double>(), 1.2722090778658726, 1e-6, "max");
  }
}

// The other pairings of evo_rpe on the same files. No saved evo result exists for these; the
// numbers come from tools/evo_rpe_reference.py (an independent numpy/scipy reimplementation of
// evo's RPE, which reproduces the saved result above to 4e-15), e.g.
//   tools/evo_rpe_reference.py --format kitti KITTI_00_gt.txt KITTI_00_ORB.txt --delta 10 --unit m
//       --all-pairs
// tests/eval/evo_parity.py compares the full statistics live.
TEST(EvalEvoReference, Kitti00OrbRpeOtherPairingsMatchTheReimplementation) {
  struct Case {
    double delta;
    const char* unit;
    bool all_pairs, from_ref;
    int pairs;
    double trans_rmse, rot_rmse_deg;
  };
  const Case cases[] = {
      {10, "m", false, false, 353, 0.22626134329310083, 0.649944247404255},
      {10, "m", false, true, 356, 0.21814124995364584, 0},
      {10, "m", true, false, 4533, 0.23076404868596073, 0},
      {100, "f", false, false, 45, 1.053256076685168, 0},
      {100, "f", true, false, 4441, 1.1491921364990125, 0.882229040676254},
  };
  for (const Case& c : cases) {
    EvalOptions o;
    o.format = "kitti";
    o.gt = dataDir() + "/evo_test_data/KITTI_00_gt.txt";
    o.est = dataDir() + "/evo_test_data/KITTI_00_ORB.txt";
    o.align = "none";
    o.rpe_delta = c.delta;
    o.rpe_unit = c.unit;
    o.rpe_all_pairs = c.all_pairs;
    o.rpe_pairs_from_reference = c.from_ref;
    const auto j = evalJson(o);
    const std::string what = std::to_string(c.delta) + c.unit + (c.all_pairs ? " all" : "") +
                             (c.from_ref ? " from reference" : "");
    EXPECT_EQ(j["rpe"]["pairs"].get<int>(), c.pairs) << what;
    expectRelNear(j["rpe"]["translation_m"]["rmse"].get<double>(), c.trans_rmse, 1e-6,
                  what.c_str());
    if (c.rot_rmse_deg > 0) {
      expectRelNear(j["rpe"]["rotation_deg"]["rmse"].get<double>(), c.rot_rmse_deg, 1e-6,
                    what.c_str());
    }
  }
}

// OpenVINS eval-error.dox reports, for an OpenVINS run on V1_01_easy with posyaw alignment,
// rmse_pos 0.055 m and rmse_ori 0.677 deg. evo's V101_openvins.txt is a comparable run.
TEST(EvalEvoReference, V101OpenVinsPosYawIsInThePublishedRange) {
  EvalOptions o;
  o.gt = dataDir() + "/openvins_euroc_groundtruth/V1_01_easy.txt";
  o.est = dataDir() + "/evo_test_data/V101_openvins.txt";
  o.align = "posyaw";
  const auto j = evalJson(o);
  EXPECT_GT(j["matched"].get<int>(), 2700);
  const double rmse = j["ate"]["translation_m"]["rmse"].get<double>();
  EXPECT_GT(rmse, 0.02);
  EXPECT_LT(rmse, 0.12);
  EXPECT_LT(j["ate"]["rotation_deg"]["rmse"].get<double>(), 2.0);
}

TEST(EvalCommand, TableOutputAndPlots) {
  const auto dir = scratch("eval_plots");
  EvalOptions o;
  o.gt = dataDir() + "/evo_test_data/V102_groundtruth.csv";
  o.est = dataDir() + "/evo_test_data/V102.txt";
  o.format = "euroc";
  o.align = "sim3";
  for (const std::string ext : {"png", "svg"}) {
    o.plot = (dir / ("plot." + ext)).string();
    std::ostringstream out, err;
    ASSERT_EQ(runEval(o, out, err), 0) << err.str();
    EXPECT_NE(out.str().find("ATE trans [m]"), std::string::npos);
    EXPECT_NE(out.str().find("RPE rot [deg] /1m"), std::string::npos);
    ASSERT_TRUE(fs::exists(o.plot));
  }
  const cv::Mat png = cv::imread((dir / "plot.png").string());
  ASSERT_FALSE(png.empty());
  EXPECT_EQ(png.cols, 1200);
  EXPECT_EQ(png.rows, 620);
  // Trajectory colour (estimate, BGR 189,114,0) must actually be drawn.
  int est_pixels = 0;
  for (int r = 0; r < png.rows; ++r) {
    for (int c = 0; c < png.cols; ++c) {
      const auto& px = png.at<cv::Vec3b>(r, c);
      if (px[0] > 150 && px[1] > 80 && px[1] < 150 && px[2] < 60) ++est_pixels;
    }
  }
  EXPECT_GT(est_pixels, 300);
  std::ifstream svg(dir / "plot.svg");
  std::stringstream ss;
  ss << svg.rdbuf();
  const std::string s = ss.str();
  EXPECT_EQ(s.rfind("<?xml", 0), 0u);
  EXPECT_NE(s.find("</svg>"), std::string::npos);
  EXPECT_NE(s.find("ground truth"), std::string::npos);
  EXPECT_NE(s.find("x [m]"), std::string::npos);
  EXPECT_GE(std::count(s.begin(), s.end(), '\n'), 30);
}

// A position-only reference (a GNSS track: identity orientations) gets no rotation rows.
TEST(EvalCommand, PositionOnlyGroundTruthReportsNoRotationError) {
  const auto dir = scratch("eval_position_only");
  const auto gt =
      superodom::readTumTrajectory(dataDir() + "/evo_test_data/fr2_desk_groundtruth.txt");
  std::vector<superodom::StampedPose> positions = gt;
  for (auto& p : positions) p.q = Eigen::Quaterniond::Identity();
  const std::string gt_path = (dir / "positions.tum").string();
  superodom::writeTumTrajectory(gt_path, positions);
  EvalOptions o;
  o.gt = gt_path;
  o.est = dataDir() + "/evo_test_data/fr2_desk_ORB.txt";
  std::ostringstream out, err;
  ASSERT_EQ(runEval(o, out, err), 0) << err.str();
  EXPECT_NE(out.str().find("ATE trans [m]"), std::string::npos) << out.str();
  EXPECT_EQ(out.str().find("ATE rot"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("no orientation"), std::string::npos) << out.str();
  o.json = true;
  std::ostringstream jout;
  ASSERT_EQ(runEval(o, jout, err), 0) << err.str();
  const auto j = nlohmann::json::parse(jout.str());
  EXPECT_TRUE(j["ate"]["rotation_deg"].is_null());
  EXPECT_FALSE(j["ground_truth_has_orientation"].get<bool>());
  // The translation figures are those of the full ground truth (evo: 0.008119 m).
  EXPECT_NEAR(j["ate"]["translation_m"]["rmse"].get<double>(), 0.0081189, 5e-7);
}

// --horizontal ignores a vertical offset that grows along the reference (a GNSS altitude drift):
// the estimate is the ground truth plus 1 m of z per 10 s; in 3D that is an error, in the plane
// it is none.
TEST(EvalCommand, HorizontalIgnoresVerticalDrift) {
  const auto dir = scratch("eval_horizontal");
  const auto gt =
      superodom::readTumTrajectory(dataDir() + "/evo_test_data/fr2_desk_groundtruth.txt");
  std::vector<superodom::StampedPose> est = gt;
  for (auto& p : est) p.p.z() += 1e-10 * static_cast<double>(p.t - gt.front().t);  // 0.1 m/s
  const std::string est_path = (dir / "est.tum").string();
  superodom::writeTumTrajectory(est_path, est);
  EvalOptions o;
  o.gt = dataDir() + "/evo_test_data/fr2_desk_groundtruth.txt";
  o.est = est_path;
  o.align = "posyaw";
  o.json = true;
  std::ostringstream out3, outh, err;
  ASSERT_EQ(runEval(o, out3, err), 0) << err.str();
  o.horizontal = true;
  ASSERT_EQ(runEval(o, outh, err), 0) << err.str();
  const auto j3 = nlohmann::json::parse(out3.str()), jh = nlohmann::json::parse(outh.str());
  EXPECT_GT(j3["ate"]["translation_m"]["rmse"].get<double>(), 0.5);
  EXPECT_LT(jh["ate"]["translation_m"]["rmse"].get<double>(), 1e-4);  // file precision
  EXPECT_TRUE(jh["horizontal"].get<bool>());
}

TEST(EvalCommand, BadInputGivesOneMessageAndNonZero) {
  const auto dir = scratch("eval_bad");
  EvalOptions o;
  o.gt = dataDir() + "/evo_test_data/fr2_desk_groundtruth.txt";
  o.est = (dir / "missing.txt").string();
  std::ostringstream out, err;
  EXPECT_EQ(runEval(o, out, err), 1);
  EXPECT_NE(err.str().find("missing.txt: cannot open"), std::string::npos);
  // Different clocks: nothing associates.
  o.est = dataDir() + "/evo_test_data/V102.txt";
  err.str("");
  EXPECT_EQ(runEval(o, out, err), 2);
  EXPECT_NE(err.str().find("only 0 of 807"), std::string::npos);
  o.est = dataDir() + "/evo_test_data/fr2_desk_ORB.txt";
  o.align = "bogus";
  err.str("");
  EXPECT_EQ(runEval(o, out, err), 1);
  EXPECT_NE(err.str().find("unknown alignment 'bogus'"), std::string::npos);
  o.align = "se3";
  o.plot = (dir / "plot.jpg").string();
  err.str("");
  EXPECT_EQ(runEval(o, out, err), 1);
  EXPECT_NE(err.str().find(".png or .svg"), std::string::npos);
}

TEST(PlotTicks, NiceSpacing) {
  const auto t = niceTicks(-3.2, 11.7);
  ASSERT_GE(t.size(), 3u);
  EXPECT_DOUBLE_EQ(t[1] - t[0], 5.0 / 2.0 * 2.0 / 2.0 * 2.0);  // step 2 or 5 family
  EXPECT_GE(t.front(), -3.2);
  EXPECT_LE(t.back(), 11.7 + 1e-9);
}

// gnss-track on the real husky bag: README says the extent is about 57 m east-west and 146 m
// north-south and the last fix is 13.4 m E and -1.4 m N of the first.
TEST(GnssTrack, HuskyBagToLocalEnu) {
  const auto dir = scratch("gnss_track");
  const std::string bag = dataDir() + "/robot_localization_husky_test1/test1.bag";
  const std::string out = (dir / "gps.tum").string();
  std::ostringstream err;
  ASSERT_EQ(runGnssTrack(bag, "/fix", out, err), 0) << err.str();
  const auto track = readTumTrajectory(out);
  ASSERT_EQ(track.size(), 989u);
  EXPECT_LT(track.front().p.norm(), 1e-9);
  double xmin = 0, xmax = 0, ymin = 0, ymax = 0;
  for (const auto& sp : track) {
    xmin = std::min(xmin, sp.p.x());
    xmax = std::max(xmax, sp.p.x());
    ymin = std::min(ymin, sp.p.y());
    ymax = std::max(ymax, sp.p.y());
  }
  EXPECT_NEAR(xmax - xmin, 57.0, 1.5);
  EXPECT_NEAR(ymax - ymin, 146.0, 1.5);
  EXPECT_NEAR(track.back().p.x(), 13.4, 0.1);
  EXPECT_NEAR(track.back().p.y(), -1.4, 0.1);
  // Independent check of the last fix (gps_fix.csv) with the WGS-84 meridian and prime-vertical
  // radii at the origin: good to ~1e-5 relative over 150 m.
  const double lat0 = 42.3758120000, lon0 = -71.1473946667;
  const double lat1 = 42.3757998333, lon1 = -71.1472321667;
  const double a = 6378137.0, f = 1 / 298.257223563, e2 = f * (2 - f);
  const double s = std::sin(lat0 * M_PI / 180), w = std::sqrt(1 - e2 * s * s);
  const double M = a * (1 - e2) / (w * w * w), N = a / w;
  EXPECT_NEAR(track.back().p.y(), (lat1 - lat0) * M_PI / 180 * M, 0.01);
  EXPECT_NEAR(track.back().p.x(), (lon1 - lon0) * M_PI / 180 * N * std::cos(lat0 * M_PI / 180),
              0.01);
  EXPECT_EQ(runGnssTrack(bag, "/imu/data", out, err), 1);
  EXPECT_NE(err.str().find("has type sensor_msgs/Imu"), std::string::npos) << err.str();
}
