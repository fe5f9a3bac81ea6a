// The ROS1 bag source on the real robot_localization test1.bag, cross-checked against the CSV
// exports made with python3-rosbag, plus corruption and truncation robustness.
#include "core/io/rosbag_source.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {

const std::string kBagDir = test::dataDir() + "/robot_localization_husky_test1";
const std::string kBag = kBagDir + "/test1.bag";

SourceConfig huskyConfig(const std::string& path = kBag) {
  SourceConfig c;
  c.type = "rosbag";
  c.path = path;
  c.topics = {{"/imu/data", "imu"}, {"/husky_velocity_controller/odom", "wheel"}, {"/fix", "gps"}};
  return c;
}

std::vector<std::vector<double>> readCsv(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    std::vector<double> row;
    std::string tok;
    while (std::getline(ss, tok, ',')) row.push_back(std::stod(tok));
    rows.push_back(row);
  }
  return rows;
}

// 10 significant digits in the CSV export.
void expectNear10(double a, double b) { EXPECT_NEAR(a, b, 1e-9 * std::max(1.0, std::abs(b))); }

std::vector<Measurement> readAll(Source& s) {
  std::vector<Measurement> out;
  Measurement m;
  while (s.next(m)) out.push_back(m);
  return out;
}

}  // namespace

TEST(RosbagSource, RealBagCountsOrderAndValuesMatchCsvExport) {
  auto src = makeSource(huskyConfig(), {});
  EXPECT_EQ(src->sensors().size(), 3u);
  const auto all = readAll(*src);
  std::vector<const Measurement*> imu, wheel, gps;
  for (size_t i = 0; i < all.size(); ++i) {
    if (i > 0) {
      ASSERT_GE(all[i].t, all[i - 1].t) << "at " << i;
    }
    if (all[i].sensor == "imu") imu.push_back(&all[i]);
    if (all[i].sensor == "wheel") wheel.push_back(&all[i]);
    if (all[i].sensor == "gps") gps.push_back(&all[i]);
  }
  ASSERT_EQ(imu.size(), 11865u);
  ASSERT_EQ(wheel.size(), 3952u);
  ASSERT_EQ(gps.size(), 989u);
  EXPECT_EQ(src->stats().delivered, 11865u + 3952u + 989u);
  EXPECT_EQ(src->stats().malformed, 0u);
  EXPECT_DOUBLE_EQ(src->progress(), 1.0);

  const auto imu_csv = readCsv(kBagDir + "/imu.csv");
  ASSERT_EQ(imu_csv.size(), imu.size());
  for (size_t i = 0; i < imu.size(); ++i) {
    EXPECT_NEAR(imu[i]->t * 1e-9, imu_csv[i][0], 2e-6);
    for (int k = 0; k < 3; ++k) {
      expectNear10(imu[i]->imu.gyro[k], imu_csv[i][6 + k]);
      expectNear10(imu[i]->imu.acc[k], imu_csv[i][9 + k]);
    }
  }
  const auto odom_csv = readCsv(kBagDir + "/wheel_odom.csv");
  ASSERT_EQ(odom_csv.size(), wheel.size());
  for (size_t i = 0; i < wheel.size(); ++i) {
    EXPECT_EQ(wheel[i]->kind, SOD_MEAS_WHEEL);
    expectNear10(wheel[i]->wheel.linear[0], odom_csv[i][9]);
    expectNear10(wheel[i]->wheel.angular[2], odom_csv[i][14]);
  }
  EXPECT_DOUBLE_EQ(wheel[0]->wheel.covariance[0], 0.001);
  EXPECT_DOUBLE_EQ(wheel[0]->wheel.covariance[35], 0.03);
  const auto fix_csv = readCsv(kBagDir + "/gps_fix.csv");
  ASSERT_EQ(fix_csv.size(), gps.size());
  for (size_t i = 0; i < gps.size(); ++i) {
    expectNear10(gps[i]->gnss.latitude_deg, fix_csv[i][2]);
    expectNear10(gps[i]->gnss.longitude_deg, fix_csv[i][3]);
    expectNear10(gps[i]->gnss.altitude_m, fix_csv[i][4]);
    EXPECT_EQ(gps[i]->gnss.status, static_cast<int>(fix_csv[i][5]));
    EXPECT_EQ(gps[i]->gnss.covariance_type, static_cast<int>(fix_csv[i][7]));
    EXPECT_DOUBLE_EQ(gps[i]->gnss.position_covariance[0], fix_csv[i][8]);
    EXPECT_DOUBLE_EQ(gps[i]->gnss.position_covariance[8], fix_csv[i][10]);
  }
}

TEST(RosbagSource, TimeOffsetAndCrop) {
  SourceConfig cfg = huskyConfig();
  cfg.start_offset_s = 100.0;
  cfg.duration_s = 10.0;
  auto src = makeSource(cfg, {{"imu", 0.25}});
  const sod_time_ns b = src->startTime() + 100000000000LL;
  const sod_time_ns e = b + 10000000000LL;
  EXPECT_NEAR((src->endTime() - src->startTime()) * 1e-9, 395.3, 0.1);  // README: 395.3 s
  const auto all = readAll(*src);
  size_t imu = 0, fix = 0;
  for (const auto& m : all) {
    EXPECT_GE(m.t, b);
    EXPECT_LE(m.t, e);
    imu += m.sensor == "imu";
    fix += m.sensor == "gps";
  }
  EXPECT_NEAR(static_cast<double>(imu), 300.0, 3.0);  // 30 Hz
  EXPECT_NEAR(static_cast<double>(fix), 25.0, 1.0);   // 2.5 Hz
  // The offset shifts every IMU stamp by exactly 0.25 s.
  auto plain = makeSource(huskyConfig(), {});
  Measurement m0, m1;
  auto shifted = makeSource(huskyConfig(), {{"imu", 0.25}});
  while (plain->next(m0) && m0.sensor != "imu") {
  }
  while (shifted->next(m1) && m1.sensor != "imu") {
  }
  EXPECT_EQ(m1.t - m0.t, 250000000LL);
}

TEST(RosbagSource, MissingTopicListsWhatTheBagHas) {
  SourceConfig cfg = huskyConfig();
  cfg.topics["/velodyne_points"] = "lidar";
  try {
    makeSource(cfg, {});
    FAIL() << "expected SourceError";
  } catch (const SourceError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("/velodyne_points is not in the bag"), std::string::npos) << w;
    EXPECT_NE(w.find("/imu/data (sensor_msgs/Imu, 11865 msgs)"), std::string::npos) << w;
    EXPECT_NE(w.find("/fix (sensor_msgs/NavSatFix, 989 msgs)"), std::string::npos) << w;
  }
  EXPECT_THROW(readGroundTruth(kBag, "/fix"), SourceError);  // wrong type
  cfg.path = "/nonexistent.bag";
  EXPECT_THROW(makeSource(cfg, {}), SourceError);
}

TEST(RosbagSource, ListTopicsAndNavSatFixes) {
  const auto topics = listBagTopics(kBag);
  ASSERT_EQ(topics.size(), 3u);
  const auto fixes = readNavSatFixes(kBag, "/fix");
  ASSERT_EQ(fixes.size(), 989u);
  EXPECT_NEAR(fixes[0].fix.latitude_deg, 42.3758120000, 1e-9);
  EXPECT_EQ(fixes[0].fix.status, 1);
}

// Truncating the real bag anywhere must give a SourceError naming the file, never a crash.
TEST(RosbagSource, TruncatedBagsAreRefusedWithByteOffset) {
  const auto dir = test::scratchDir("bag_trunc");
  std::ifstream in(kBag, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (double frac : {0.0, 0.001, 0.003, 0.1, 0.5, 0.9, 0.999, 0.9999}) {
    const size_t len = static_cast<size_t>(frac * static_cast<double>(bytes.size()));
    const std::string path = (dir / ("t" + std::to_string(len) + ".bag")).string();
    std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(len));
    try {
      auto src = makeSource(huskyConfig(path), {});
      readAll(*src);
      FAIL() << "truncated bag of " << len << " bytes was accepted";
    } catch (const SourceError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      if (len >= 13) {
        EXPECT_NE(std::string(e.what()).find("at byte"), std::string::npos) << e.what();
      }
    }
  }
}

// Flipping bytes anywhere: either the bag still reads (a flipped value) or a SourceError.
TEST(RosbagSource, FlippedBytesNeverCrash) {
  const auto dir = test::scratchDir("bag_flip");
  std::ifstream in(kBag, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::mt19937 rng(1234);
  std::uniform_int_distribution<size_t> pos(0, bytes.size() - 1);
  std::vector<size_t> positions = {
      0, 5, 20, 60, 100, 4200, 4300, bytes.size() - 100, bytes.size() - 10};
  for (int i = 0; i < 8; ++i) positions.push_back(pos(rng));
  int errors = 0;
  for (size_t p : positions) {
    std::string copy = bytes;
    copy[p] = static_cast<char>(copy[p] ^ 0x5A);
    const std::string path = (dir / "flip.bag").string();
    std::ofstream(path, std::ios::binary | std::ios::trunc)
        .write(copy.data(), static_cast<std::streamsize>(copy.size()));
    try {
      auto src = makeSource(huskyConfig(path), {});
      readAll(*src);
    } catch (const SourceError& e) {
      ++errors;
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  }
  EXPECT_GE(errors, 4);  // the header and index positions at least are detected
}
