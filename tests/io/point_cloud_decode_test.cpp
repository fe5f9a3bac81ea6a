// PointCloud2 layouts of common LiDAR drivers, built byte by byte.
#include "core/io/point_cloud_decode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

using namespace superodom;

namespace {

struct Builder {
  PointCloud2View view;
  std::vector<uint8_t> bytes;
  Builder(uint32_t step, uint32_t n) {
    view.point_step = step;
    view.width = n;
    view.height = 1;
    view.row_step = step * n;
    bytes.assign(static_cast<size_t>(step) * n, 0);
  }
  void field(const std::string& name, uint32_t off, uint8_t type) {
    view.fields.push_back({name, off, type, 1});
  }
  template <typename T>
  void put(uint32_t i, uint32_t off, T v) {
    std::memcpy(bytes.data() + i * view.point_step + off, &v, sizeof(T));
  }
  PointCloud2View done() {
    view.data = bytes.data();
    view.data_size = bytes.size();
    return view;
  }
};

}  // namespace

TEST(PointCloudDecode, OusterLayoutWithUint32NanosecondsAndUint8Ring) {
  // Ouster: x y z (pad) intensity t(uint32 ns) reflectivity ring(uint8) ..., point_step 48.
  Builder b(48, 3);
  b.field("x", 0, 7);
  b.field("y", 4, 7);
  b.field("z", 8, 7);
  b.field("intensity", 16, 7);
  b.field("t", 20, 6);
  b.field("reflectivity", 24, 4);
  b.field("ring", 26, 2);
  for (uint32_t i = 0; i < 3; ++i) {
    b.put<float>(i, 0, 1.0f + i);
    b.put<float>(i, 4, 2.0f);
    b.put<float>(i, 8, 3.0f);
    b.put<float>(i, 16, 50.0f * i);
    b.put<uint32_t>(i, 20, 1000000u * i + 7);
    b.put<uint8_t>(i, 26, static_cast<uint8_t>(60 + i));
  }
  b.put<float>(1, 4, std::numeric_limits<float>::quiet_NaN());  // dropped
  PointCloudData out;
  std::string why;
  ASSERT_TRUE(decodePointCloud2(b.done(), out, why)) << why;
  ASSERT_EQ(out.size(), 2u);
  EXPECT_FLOAT_EQ(out.xyz[3], 3.0f);
  EXPECT_EQ(out.time_offset, (std::vector<int64_t>{7, 2000007}));
  EXPECT_EQ(out.ring, (std::vector<uint16_t>{60, 62}));
  EXPECT_FLOAT_EQ(out.intensity[1], 100.0f);
}

TEST(PointCloudDecode, VelodyneFieldsInAnyOrder) {
  Builder b(22, 2);
  b.field("time", 0, 7);
  b.field("ring", 4, 4);
  b.field("intensity", 6, 7);
  b.field("z", 10, 7);
  b.field("y", 14, 7);
  b.field("x", 18, 7);
  b.put<float>(1, 0, 0.05f);
  b.put<uint16_t>(1, 4, 31);
  b.put<float>(1, 18, -4.0f);
  PointCloudData out;
  std::string why;
  ASSERT_TRUE(decodePointCloud2(b.done(), out, why)) << why;
  EXPECT_FLOAT_EQ(out.xyz[3], -4.0f);
  EXPECT_NEAR(out.time_offset[1], 50000000, 2);
  EXPECT_EQ(out.ring[1], 31);
}

TEST(PointCloudDecode, LivoxOffsetTimeAndAbsoluteTimestamp) {
  Builder a(20, 1);
  a.field("x", 0, 7);
  a.field("y", 4, 7);
  a.field("z", 8, 7);
  a.field("offset_time", 12, 6);
  a.field("line", 16, 2);
  a.put<uint32_t>(0, 12, 123456u);
  PointCloudData out;
  std::string why;
  ASSERT_TRUE(decodePointCloud2(a.done(), out, why));
  EXPECT_EQ(out.time_offset, (std::vector<int64_t>{123456}));
  EXPECT_TRUE(out.ring.empty());

  Builder b(32, 1);
  b.field("x", 0, 8);
  b.field("y", 8, 8);
  b.field("z", 16, 8);
  b.field("timestamp", 24, 8);
  b.put<double>(0, 0, 10.5);
  b.put<double>(0, 24, 1600000000.25);
  PointCloud2View v = b.done();
  v.stamp = 1600000000000000000LL;
  ASSERT_TRUE(decodePointCloud2(v, out, why));
  EXPECT_FLOAT_EQ(out.xyz[0], 10.5f);
  EXPECT_NEAR(out.time_offset[0], 250000000, 1000);
}

TEST(PointCloudDecode, BadLayoutsAreRejectedWithReason) {
  PointCloudData out;
  std::string why;
  Builder a(8, 2);
  a.field("x", 0, 7);
  a.field("y", 4, 7);
  EXPECT_FALSE(decodePointCloud2(a.done(), out, why));
  EXPECT_EQ(why, "no x, y, z fields");
  Builder b(8, 2);
  b.field("x", 0, 7);
  b.field("y", 4, 7);
  b.field("z", 8, 7);  // beyond point_step
  EXPECT_FALSE(decodePointCloud2(b.done(), out, why));
  EXPECT_NE(why.find("does not fit"), std::string::npos);
  Builder c(12, 4);
  c.field("x", 0, 7);
  c.field("y", 4, 7);
  c.field("z", 8, 7);
  PointCloud2View v = c.done();
  v.data_size = 20;
  EXPECT_FALSE(decodePointCloud2(v, out, why));
  EXPECT_NE(why.find("too small"), std::string::npos);
  v = c.done();
  v.is_bigendian = true;
  EXPECT_FALSE(decodePointCloud2(v, out, why));
  Builder d(12, 1);
  d.field("x", 0, 9);
  EXPECT_FALSE(decodePointCloud2(d.done(), out, why));
  EXPECT_NE(why.find("unknown datatype"), std::string::npos);
}

// Overlapping or repeated fields decoded to garbage coordinates and reached the plugin: now the
// cloud is refused with the reason (the sources count it as malformed).
TEST(PointCloudDecode, OverlappingOrRepeatedFieldsAreRejected) {
  PointCloudData out;
  std::string why;
  Builder a(12, 2);
  a.field("x", 0, 7);
  a.field("y", 2, 7);  // starts inside x
  a.field("z", 8, 7);
  EXPECT_FALSE(decodePointCloud2(a.done(), out, why));
  EXPECT_EQ(why, "fields 'x' (bytes 0..3) and 'y' (bytes 2..5) overlap");
  EXPECT_TRUE(out.xyz.empty());
  Builder b(16, 2);
  b.field("x", 0, 7);
  b.field("y", 4, 7);
  b.field("z", 8, 7);
  b.field("time", 8, 7);  // the per-point time on top of z
  EXPECT_FALSE(decodePointCloud2(b.done(), out, why));
  EXPECT_NE(why.find("overlap"), std::string::npos) << why;
  Builder c(16, 2);
  c.field("x", 0, 7);
  c.field("y", 4, 7);
  c.field("z", 8, 7);
  c.field("x", 12, 7);
  EXPECT_FALSE(decodePointCloud2(c.done(), out, why));
  EXPECT_EQ(why, "field 'x' appears twice");
  // A field the decoder does not read may sit anywhere (padding, vendor data).
  Builder d(16, 2);
  d.field("x", 0, 7);
  d.field("y", 4, 7);
  d.field("z", 8, 7);
  d.field("vendor", 2, 6);
  EXPECT_TRUE(decodePointCloud2(d.done(), out, why)) << why;
}

// A per-point time that is NaN (or absurdly far from the stamp) became offset 0 and the cloud
// was fed to the plugin; now the cloud is refused naming the point and the field.
TEST(PointCloudDecode, NonFiniteOrAbsurdPerPointTimeIsRejected) {
  PointCloudData out;
  std::string why;
  for (const float t :
       {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(), 1e6f}) {
    Builder b(16, 3);
    b.field("x", 0, 7);
    b.field("y", 4, 7);
    b.field("z", 8, 7);
    b.field("time", 12, 7);
    for (uint32_t i = 0; i < 3; ++i) b.put<float>(i, 0, 1.0f + static_cast<float>(i));
    b.put<float>(0, 12, 0.0f);
    b.put<float>(1, 12, 0.05f);
    b.put<float>(2, 12, t);
    EXPECT_FALSE(decodePointCloud2(b.done(), out, why)) << t;
    EXPECT_NE(why.find("point 2 has per-point time"), std::string::npos) << why;
    EXPECT_NE(why.find("field 'time'"), std::string::npos) << why;
    EXPECT_TRUE(out.xyz.empty() && out.time_offset.empty());
  }
  // Within the bound the times pass as before.
  Builder ok(16, 2);
  ok.field("x", 0, 7);
  ok.field("y", 4, 7);
  ok.field("z", 8, 7);
  ok.field("time", 12, 7);
  ok.put<float>(1, 12, 0.0625f);
  ASSERT_TRUE(decodePointCloud2(ok.done(), out, why)) << why;
  EXPECT_EQ(out.time_offset, (std::vector<int64_t>{0, 62500000}));
}
