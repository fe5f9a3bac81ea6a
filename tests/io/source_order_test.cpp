// The ordering machinery shared by all sources: reorder window, drops, offsets, stereo merging.
#include <gtest/gtest.h>

#include "core/io/source.h"

using namespace superodom;

namespace {

// A scripted reader: hands out the given (sensor, t[ms], kind) sequence in file order.
class ScriptedSource : public OrderedSource {
 public:
  struct Item {
    std::string sensor;
    int64_t t_ms;
    sod_measurement_kind kind = SOD_MEAS_IMU;
  };
  ScriptedSource(const SourceConfig& cfg, const std::map<std::string, double>& offsets,
                 std::vector<Item> items)
      : OrderedSource(cfg, offsets), items_(std::move(items)) {
    initCrop();
  }
  sod_time_ns startTime() const override { return 0; }
  sod_time_ns endTime() const override { return 10000000000LL; }
  std::vector<std::string> sensors() const override { return {}; }

 protected:
  bool readRaw(Measurement& out) override {
    if (next_ >= items_.size()) return false;
    const Item& it = items_[next_++];
    out = Measurement{};
    out.sensor = it.sensor;
    out.t = it.t_ms * 1000000LL;
    out.kind = it.kind;
    if (it.kind == SOD_MEAS_IMAGE) {
      ImageData d;
      d.width = d.height = d.stride = 1;
      d.data = {static_cast<uint8_t>(it.sensor.size())};
      out.images.push_back(d);
    }
    return true;
  }

 private:
  std::vector<Item> items_;
  size_t next_ = 0;
};

std::vector<int64_t> drainMs(Source& s, std::vector<std::string>* sensors = nullptr) {
  std::vector<int64_t> t;
  Measurement m;
  while (s.next(m)) {
    t.push_back(m.t / 1000000LL);
    if (sensors) sensors->push_back(m.sensor + ":" + std::to_string(m.images.size()));
  }
  return t;
}

}  // namespace

TEST(OrderedSource, ReordersWithinWindowAndDropsBeyond) {
  SourceConfig cfg;
  cfg.reorder_window_s = 0.05;
  // 30 ms late: reordered. 200 ms late: beyond the 50 ms window, dropped.
  ScriptedSource s(cfg, {},
                   {{"a", 100},
                    {"a", 110},
                    {"a", 140},
                    {"b", 120},
                    {"a", 150},
                    {"a", 400},
                    {"a", 500},
                    {"b", 250},
                    {"a", 600}});
  const auto t = drainMs(s);
  EXPECT_EQ(t, (std::vector<int64_t>{100, 110, 120, 140, 150, 400, 500, 600}));
  EXPECT_EQ(s.stats().reordered, 1u);
  EXPECT_EQ(s.stats().dropped_out_of_order, 1u);
  EXPECT_EQ(s.stats().delivered, 8u);
  ASSERT_FALSE(s.stats().events.empty());
  EXPECT_NE(s.stats().events[0].find("dropped out-of-order b"), std::string::npos);
}

TEST(OrderedSource, OffsetsApplyPerSensorAndCropIsInHostTime) {
  SourceConfig cfg;
  cfg.start_offset_s = 0.2;
  cfg.duration_s = 0.3;
  // b's clock runs 100 ms behind: +0.1 s offset brings it to host time.
  ScriptedSource s(
      cfg, {{"b", 0.1}},
      {{"a", 100}, {"b", 110}, {"a", 250}, {"b", 160}, {"a", 490}, {"a", 510}, {"b", 420}});
  EXPECT_EQ(drainMs(s), (std::vector<int64_t>{210, 250, 260, 490}));
}

TEST(OrderedSource, StereoHalvesMergeWithin1msAndOrphansAreCounted) {
  SourceConfig cfg;
  cfg.stereo_pairs = {{"left", "right"}};
  ScriptedSource s(cfg, {},
                   {{"left", 100, SOD_MEAS_IMAGE},
                    {"right", 100, SOD_MEAS_IMAGE},
                    {"imu", 101},
                    {"right", 150, SOD_MEAS_IMAGE},
                    {"left", 151, SOD_MEAS_IMAGE},
                    {"left", 200, SOD_MEAS_IMAGE},
                    {"right", 203, SOD_MEAS_IMAGE},
                    {"imu", 400}});
  std::vector<std::string> who;
  const auto t = drainMs(s, &who);
  EXPECT_EQ(t, (std::vector<int64_t>{100, 101, 151, 400}));
  EXPECT_EQ(who, (std::vector<std::string>{"left:2", "imu:0", "left:2", "imu:0"}));
  EXPECT_EQ(s.stats().unpaired_stereo, 2u);  // 200 and 203 differ by 3 ms
}

TEST(MakeSource, UnknownTypeIsAConfigError) {
  SourceConfig cfg;
  cfg.type = "mcap";
  EXPECT_THROW(makeSource(cfg, {}), ConfigError);
}
