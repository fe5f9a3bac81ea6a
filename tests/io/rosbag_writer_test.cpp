// RosbagWriter round trip: every message type written, read back through makeSource.
#include "core/io/rosbag_writer.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/io/rosbag_source.h"
#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {
constexpr sod_time_ns kT0 = 1600000000000000000LL;

ImageData makeImage(sod_image_encoding enc, uint32_t w, uint32_t h, uint32_t bpp, uint8_t seed) {
  ImageData d;
  d.width = w;
  d.height = h;
  d.stride = w * bpp + 4;  // padded rows must survive
  d.encoding = enc;
  d.data.resize(static_cast<size_t>(d.stride) * h);
  for (size_t i = 0; i < d.data.size(); ++i) d.data[i] = static_cast<uint8_t>(seed + 7 * i);
  return d;
}
}  // namespace

TEST(RosbagWriter, RoundTripOfEveryTypeThroughMakeSource) {
  const auto dir = test::scratchDir("bag_roundtrip");
  const std::string path = (dir / "sim.bag").string();
  PointCloudData cloud;
  for (int i = 0; i < 100; ++i) {
    cloud.xyz.insert(cloud.xyz.end(), {0.1f * i, -0.2f * i, 1.5f});
    cloud.intensity.push_back(static_cast<float>(i));
    cloud.ring.push_back(static_cast<uint16_t>(i % 16));
    cloud.time_offset.push_back(i * 1000000LL);  // 1 ms apart
  }
  GnssData fix;
  fix.status = SOD_GNSS_SBAS_FIX;
  fix.latitude_deg = 42.3758;
  fix.longitude_deg = -71.1474;
  fix.altitude_m = 7.3;
  fix.position_covariance[0] = 0.81;
  fix.position_covariance[8] = 3.24;
  fix.covariance_type = SOD_GNSS_COV_DIAGONAL_KNOWN;
  std::array<double, 36> cov{};
  cov[0] = 0.001;
  cov[35] = 0.03;
  {
    RosbagWriter w(path);
    for (int i = 0; i < 200; ++i) {
      ImuData imu;
      imu.gyro[2] = 0.01 * i;
      imu.acc[2] = 9.81;
      w.writeImu("/imu", "imu_link", imu, kT0 + i * 5000000LL);
    }
    w.writePointCloud("/points", "lidar", cloud, kT0 + 100000000LL);
    w.writeImage("/left", makeImage(SOD_IMAGE_MONO8, 8, 4, 1, 1), kT0 + 200000000LL);
    w.writeImage("/right", makeImage(SOD_IMAGE_MONO8, 8, 4, 1, 2), kT0 + 200500000LL);
    w.writeImage("/color", makeImage(SOD_IMAGE_BGR8, 5, 3, 3, 3), kT0 + 300000000LL);
    w.writeImage("/depth", makeImage(SOD_IMAGE_MONO16, 5, 3, 2, 4), kT0 + 310000000LL);
    w.writeNavSatFix("/fix", "gps", fix, kT0 + 400000000LL);
    w.writeOdometry("/odom", "odom", "base_link", {1, 2, 0},
                    Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())),
                    {0.5, 0, 0}, {0, 0, 0.1}, cov, kT0 + 500000000LL);
    for (int i = 0; i < 5; ++i) {
      w.writePoseStamped("/gt", "world", Eigen::Vector3d(i, 0, 0), Eigen::Quaterniond::Identity(),
                         kT0 + i * 100000000LL);
    }
    EXPECT_FALSE(fs::exists(path));  // not published before close()
    w.close();
  }
  ASSERT_TRUE(fs::exists(path));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
  validateBagStructure(path);

  SourceConfig cfg;
  cfg.type = "rosbag";
  cfg.path = path;
  cfg.topics = {{"/imu", "imu"},     {"/points", "lidar"}, {"/left", "cam"}, {"/right", "cam_r"},
                {"/color", "color"}, {"/depth", "depth"},  {"/fix", "gps"},  {"/odom", "wheel"}};
  cfg.stereo_pairs = {{"cam", "cam_r"}};
  auto src = makeSource(cfg, {});
  Measurement m;
  int imu = 0;
  std::map<std::string, Measurement> seen;
  sod_time_ns last = 0;
  while (src->next(m)) {
    EXPECT_GE(m.t, last);
    last = m.t;
    if (m.sensor == "imu") {
      EXPECT_EQ(m.t, kT0 + imu * 5000000LL);
      EXPECT_DOUBLE_EQ(m.imu.gyro[2], 0.01 * imu);
      EXPECT_DOUBLE_EQ(m.imu.acc[2], 9.81);
      ++imu;
    } else {
      seen[m.sensor] = m;
    }
  }
  EXPECT_EQ(imu, 200);
  ASSERT_EQ(seen.size(), 6u);  // cam_r merged into cam
  const auto& pc = seen["lidar"].cloud;
  ASSERT_EQ(pc.size(), 100u);
  EXPECT_EQ(pc.xyz, cloud.xyz);
  EXPECT_EQ(pc.ring, cloud.ring);
  EXPECT_EQ(pc.intensity, cloud.intensity);
  for (size_t i = 0; i < 100; ++i) EXPECT_NEAR(pc.time_offset[i], cloud.time_offset[i], 10);
  const auto& st = seen["cam"];
  ASSERT_EQ(st.images.size(), 2u);
  EXPECT_EQ(st.t, kT0 + 200000000LL);
  EXPECT_EQ(st.images[0].data, makeImage(SOD_IMAGE_MONO8, 8, 4, 1, 1).data);
  EXPECT_EQ(st.images[1].data, makeImage(SOD_IMAGE_MONO8, 8, 4, 1, 2).data);
  EXPECT_EQ(seen["color"].images.at(0).encoding, SOD_IMAGE_BGR8);
  EXPECT_EQ(seen["color"].images.at(0).stride, 19u);
  EXPECT_EQ(seen["depth"].images.at(0).encoding, SOD_IMAGE_MONO16);
  EXPECT_EQ(seen["depth"].images.at(0).data, makeImage(SOD_IMAGE_MONO16, 5, 3, 2, 4).data);
  const auto& g = seen["gps"].gnss;
  EXPECT_EQ(g.status, SOD_GNSS_SBAS_FIX);
  EXPECT_DOUBLE_EQ(g.latitude_deg, 42.3758);
  EXPECT_DOUBLE_EQ(g.position_covariance[8], 3.24);
  EXPECT_EQ(g.covariance_type, SOD_GNSS_COV_DIAGONAL_KNOWN);
  const auto& wo = seen["wheel"].wheel;
  EXPECT_DOUBLE_EQ(wo.linear[0], 0.5);
  EXPECT_DOUBLE_EQ(wo.angular[2], 0.1);
  EXPECT_DOUBLE_EQ(wo.covariance[35], 0.03);
  EXPECT_EQ(src->stats().unpaired_stereo, 0u);

  const auto gt = readGroundTruth(path, "/gt");
  ASSERT_EQ(gt.size(), 5u);
  EXPECT_EQ(gt[3].t, kT0 + 300000000LL);
  EXPECT_DOUBLE_EQ(gt[3].p.x(), 3.0);
}

TEST(RosbagWriter, DestroyedWithoutCloseLeavesNoFile) {
  const auto dir = test::scratchDir("bag_abandon");
  const std::string path = (dir / "x.bag").string();
  {
    RosbagWriter w(path);
    w.writeImu("/imu", "imu", ImuData{}, kT0);
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 0);
}

TEST(RosbagWriter, BadInputThrows) {
  const auto dir = test::scratchDir("bag_bad");
  RosbagWriter w((dir / "x.bag").string());
  EXPECT_THROW(w.writeImu("/imu", "imu", ImuData{}, 0), BagWriteError);
  PointCloudData bad;
  bad.xyz = {1, 2, 3};
  bad.ring = {1, 2};
  EXPECT_THROW(w.writePointCloud("/p", "l", bad, kT0), BagWriteError);
  ImageData img;
  img.width = 10;
  img.height = 10;
  img.stride = 10;
  EXPECT_THROW(w.writeImage("/i", img, kT0), BagWriteError);
  w.close();
  EXPECT_THROW(w.writeImu("/imu", "imu", ImuData{}, kT0), BagWriteError);
  RosbagWriter none;
  EXPECT_THROW(none.close(), BagWriteError);
  EXPECT_THROW(RosbagWriter("/nonexistent_dir_superodom/x.bag"), BagWriteError);
}
