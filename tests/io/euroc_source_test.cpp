// EuRoC folder source on the real V1_01 micro dataset.
#include "core/io/euroc_source.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {
const std::string kRoot = test::dataDir() + "/euroc_v1_01_micro_kimera";

SourceConfig eurocConfig(const std::string& path) {
  SourceConfig c;
  c.type = "euroc";
  c.path = path;
  c.topics = {{"imu0", "imu"}, {"cam0", "cam0"}, {"cam1", "cam1"}};
  c.stereo_pairs = {{"cam0", "cam1"}};
  return c;
}

// A writable copy of the micro dataset with only the first `images` stereo pairs.
fs::path copyDataset(const std::string& name, size_t images) {
  const fs::path dst = test::scratchDir(name) / "mav0";
  for (const char* cam : {"cam0", "cam1"}) {
    fs::create_directories(dst / cam / "data");
    fs::copy_file(fs::path(kRoot) / "mav0" / cam / "sensor.yaml", dst / cam / "sensor.yaml");
    std::ifstream in(fs::path(kRoot) / "mav0" / cam / "data.csv");
    std::ofstream out(dst / cam / "data.csv");
    std::string line;
    size_t n = 0;
    while (std::getline(in, line) && n <= images) {
      out << line << "\n";
      if (line[0] != '#') {
        const std::string file = line.substr(line.find(',') + 1);
        fs::copy_file(fs::path(kRoot) / "mav0" / cam / "data" / file, dst / cam / "data" / file);
      }
      ++n;
    }
  }
  fs::create_directories(dst / "imu0");
  std::ifstream in(fs::path(kRoot) / "mav0/imu0/data.csv");
  std::ofstream out(dst / "imu0/data.csv");
  std::string line;
  for (int i = 0; i < 200 && std::getline(in, line); ++i) out << line << "\n";
  return dst;
}
}  // namespace

TEST(EurocSource, RealMicroDatasetStereoMergedAndImuComplete) {
  auto src = makeSource(eurocConfig(kRoot), {});
  EXPECT_EQ(src->sensors(), (std::vector<std::string>{"cam0", "imu"}));
  EXPECT_EQ(src->startTime(), 1403715273262142976LL);
  Measurement m;
  size_t imu = 0, frames = 0;
  sod_time_ns last = 0, first_frame = 0;
  while (src->next(m)) {
    ASSERT_GE(m.t, last);
    last = m.t;
    if (m.kind == SOD_MEAS_IMU) {
      if (imu == 0) {
        EXPECT_DOUBLE_EQ(m.imu.gyro[0], -0.0020943951023931952);
        EXPECT_DOUBLE_EQ(m.imu.acc[0], 9.0874956666666655);
      }
      ++imu;
    } else {
      ASSERT_EQ(m.kind, SOD_MEAS_IMAGE);
      ASSERT_EQ(m.images.size(), 2u);
      EXPECT_EQ(m.sensor, "cam0");
      for (const auto& v : m.images) {
        EXPECT_EQ(v.width, 752u);
        EXPECT_EQ(v.height, 480u);
        EXPECT_EQ(v.encoding, SOD_IMAGE_MONO8);
      }
      if (frames == 0) first_frame = m.t;
      ++frames;
    }
  }
  EXPECT_EQ(imu, 29120u);  // README: 29120 rows
  EXPECT_EQ(frames, 40u);  // 40 stereo pairs
  EXPECT_EQ(first_frame, 1403715273262142976LL);
  EXPECT_EQ(src->stats().unpaired_stereo, 0u);
  EXPECT_DOUBLE_EQ(src->progress(), 1.0);
}

TEST(EurocSource, ParentFolderAndDurationCrop) {
  SourceConfig cfg = eurocConfig(kRoot + "/mav0");
  cfg.duration_s = 0.5;
  auto src = makeSource(cfg, {});
  Measurement m;
  size_t frames = 0, imu = 0;
  while (src->next(m)) (m.kind == SOD_MEAS_IMAGE ? frames : imu)++;
  EXPECT_EQ(frames, 11u);  // 20 Hz, both ends included
  EXPECT_EQ(imu, 101u);    // 200 Hz
}

TEST(EurocCalibration, CameraAndImuYaml) {
  const auto c = readEurocCamera(kRoot + "/mav0/cam0");
  EXPECT_EQ(c.width, 752u);
  EXPECT_EQ(c.height, 480u);
  EXPECT_DOUBLE_EQ(c.intrinsics[0], 458.654);
  EXPECT_DOUBLE_EQ(c.intrinsics[3], 248.375);
  EXPECT_EQ(c.camera_model, "pinhole");
  EXPECT_EQ(c.distortion_model, "radial-tangential");
  ASSERT_EQ(c.distortion.size(), 4u);
  EXPECT_DOUBLE_EQ(c.distortion[0], -0.28340811);
  EXPECT_DOUBLE_EQ(c.rate_hz, 20.0);
  EXPECT_NEAR(c.T_B_S.translation.x(), -0.0216401454975, 1e-12);
  const Eigen::Matrix3d R = c.T_B_S.rotation.toRotationMatrix();
  EXPECT_NEAR(R(0, 1), -0.999880929698, 1e-6);
  EXPECT_NEAR(R(1, 0), 0.999557249008, 1e-6);
  const ImuNoise n = readEurocImuNoise(kRoot + "/mav0/imu0");
  EXPECT_DOUBLE_EQ(n.gyro_noise_density, 1.6968e-04);
  EXPECT_DOUBLE_EQ(n.gyro_random_walk, 1.9393e-05);
  EXPECT_DOUBLE_EQ(n.acc_noise_density, 2.0e-3);
  EXPECT_DOUBLE_EQ(n.acc_random_walk, 3.0e-3);
  EXPECT_THROW(readEurocCamera(kRoot + "/mav0/imu0"), SourceError);  // no intrinsics
}

TEST(EurocSource, MalformedRowNamesFileAndLine) {
  const fs::path mav0 = copyDataset("euroc_bad_row", 3);
  { std::ofstream(mav0 / "imu0/data.csv", std::ios::app) << "1403715274262142976,0.1,0.2\n"; }
  try {
    makeSource(eurocConfig(mav0.string()), {});
    FAIL() << "expected SourceError";
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("imu0/data.csv:201: expected 7 columns, got 3"),
              std::string::npos)
        << e.what();
  }
}

TEST(EurocSource, MissingImageNamesTheFile) {
  const fs::path mav0 = copyDataset("euroc_missing_image", 3);
  fs::remove(mav0 / "cam1/data/1403715273312143104.png");
  auto src = makeSource(eurocConfig(mav0.string()), {});
  Measurement m;
  try {
    while (src->next(m)) {
    }
    FAIL() << "expected SourceError";
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("cam1/data/1403715273312143104.png"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(makeSource(eurocConfig("/nonexistent_euroc"), {}), SourceError);
}
