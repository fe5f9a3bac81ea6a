// The PLY/PCD input of superodom-lidar-align against hostile files: each one clear error naming
// the file, no crash inside PCL and no allocation sized by a lying header.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "point_cloud_io.h"

namespace {

namespace fs = std::filesystem;
using superodom::lidar::loadPointCloud;

std::string tempFile(const std::string& name, const std::string& bytes) {
  const fs::path d = fs::path(::testing::TempDir()) / "superodom_point_cloud_io";
  fs::create_directories(d);
  const std::string path = (d / name).string();
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

std::string pcdHeader(const std::string& count, const std::string& data, int points = 3) {
  return "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT " + count +
         "\nWIDTH " + std::to_string(points) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
         std::to_string(points) + "\nDATA " + data + "\n";
}

const char* kAsciiPoints = "0 0 0\n1 0 0\n0 1 0\n";

// The error must be one line that names the file; returns it.
std::string errorOf(const std::string& path) {
  try {
    loadPointCloud(path);
  } catch (const std::exception& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    return msg;
  }
  ADD_FAILURE() << path << " was accepted";
  return "";
}

TEST(PointCloudInput, ValidAsciiPcdAndPlyStillLoad) {
  EXPECT_EQ(loadPointCloud(tempFile("ok.pcd", pcdHeader("1 1 1", "ascii") + kAsciiPoints)).size(),
            3u);
  const std::string ply =
      "ply\nformat ascii 1.0\ncomment made by a test\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nproperty uchar intensity\nend_header\n"
      "0 0 0 1\n1 0 0 2\n0 1 0 3\n";
  EXPECT_EQ(loadPointCloud(tempFile("ok.ply", ply)).size(), 3u);
  // A binary PCD as this project writes it.
  const std::string bin = tempFile("ok_bin.pcd", "");
  superodom::lidar::savePointCloudPcd(bin, {{0, 0, 0}, {1, 2, 3}});
  EXPECT_EQ(loadPointCloud(bin).size(), 2u);
}

TEST(PointCloudInput, GarbagePcdIsRefused) {
  std::mt19937 rng(7);
  std::string bytes(4096, '\0');
  for (auto& c : bytes) c = static_cast<char>(rng());
  const std::string msg = errorOf(tempFile("garbage.pcd", bytes));
  EXPECT_NE(msg.find("cannot read point cloud"), std::string::npos) << msg;
  // Text, but not a PCD header.
  errorOf(tempFile("text.pcd", "hello world\nthis is not a point cloud\n"));
}

TEST(PointCloudInput, NegativeOrZeroCountIsRefused) {
  const std::string msg =
      errorOf(tempFile("count.pcd", pcdHeader("-1 1 1", "ascii") + kAsciiPoints));
  EXPECT_NE(msg.find("COUNT"), std::string::npos) << msg;
  errorOf(tempFile("count0.pcd", pcdHeader("0 1 1", "ascii") + kAsciiPoints));
  errorOf(tempFile("count2.pcd", pcdHeader("1 1", "ascii") + kAsciiPoints));
}

TEST(PointCloudInput, CompressedPcdWithAFalseSizeIsRefusedWithoutAllocating) {
  // The size words claim 4 GiB uncompressed for 3 points of 12 bytes.
  std::string data = pcdHeader("1 1 1", "binary_compressed");
  const uint32_t sizes[2] = {16u, 0xFFFFFFF0u};
  data.append(reinterpret_cast<const char*>(sizes), sizeof(sizes));
  data.append(16, '\x01');
  const std::string msg = errorOf(tempFile("compressed.pcd", data));
  EXPECT_NE(msg.find("uncompressed"), std::string::npos) << msg;
  // A compressed block longer than the file.
  std::string cut = pcdHeader("1 1 1", "binary_compressed");
  const uint32_t sizes2[2] = {1u << 30, 36u};
  cut.append(reinterpret_cast<const char*>(sizes2), sizeof(sizes2));
  cut.append(8, '\x01');
  errorOf(tempFile("compressed_cut.pcd", cut));
}

TEST(PointCloudInput, TruncatedOrOversizedPcdIsRefused) {
  std::string bin = pcdHeader("1 1 1", "binary", 1000);
  bin.append(100, '\0');  // 12000 bytes needed
  EXPECT_NE(errorOf(tempFile("cut.pcd", bin)).find("truncated"), std::string::npos);
  errorOf(tempFile("huge.pcd", pcdHeader("1 1 1", "binary", 2000000000)));
  errorOf(tempFile("no_points.pcd", pcdHeader("1 1 1", "ascii", 0)));
}

TEST(PointCloudInput, PlyWithoutCoordinatesIsRefused) {
  const std::string no_x =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float a\nproperty float y\n"
      "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  const std::string msg = errorOf(tempFile("no_x.ply", no_x));
  EXPECT_NE(msg.find("'x'"), std::string::npos) << msg;
  errorOf(tempFile("no_vertex.ply", "ply\nformat ascii 1.0\nelement face 0\nend_header\n"));
  errorOf(tempFile("bad_format.ply", "ply\nformat zip 1.0\nelement vertex 1\nend_header\n"));
  errorOf(tempFile("cut.ply",
                   "ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n"
                   "property float y\nproperty float z\nend_header\n0123"));
}

// The command-line tool: exit 1 with one message, for each bad file.
TEST(PointCloudInput, LidarAlignExitsNonZeroWithOneMessage) {
  const std::string good = tempFile("good.pcd", pcdHeader("1 1 1", "ascii") + kAsciiPoints);
  const std::string bad = tempFile("bad_cli.pcd", pcdHeader("-1 1 1", "ascii") + kAsciiPoints);
  const std::string cmd = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom-lidar-align " + bad +
                          " " + good + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  const int st = pclose(p);
  ASSERT_TRUE(WIFEXITED(st)) << out;
  EXPECT_EQ(WEXITSTATUS(st), 1) << out;
  EXPECT_NE(out.find("superodom-lidar-align: cannot read point cloud '" + bad + "'"),
            std::string::npos)
      << out;
}

}  // namespace
