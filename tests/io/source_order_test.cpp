// The ordering machinery shared by all sources: reorder window, drops, offsets, stereo merging.
#include <gtest/gtest.h>

#include <algorithm>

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

// --- time sanity (source.max_time_jump_s) ----------------------------------------------------

namespace {
// read = delivered + dropped by reason, on every stream.
void expectStreamCountsAddUp(const SourceStats& st) {
  for (const auto& [name, s] : st.streams)
    EXPECT_EQ(s.read, s.delivered + s.droppedTotal()) << name;
}

std::vector<ScriptedSource::Item> imuAndWheel(int64_t from_ms, int64_t to_ms) {
  std::vector<ScriptedSource::Item> v;
  for (int64_t t = from_ms; t < to_ms; t += 10) {
    v.push_back({"imu", t});
    if (t % 50 == 0) v.push_back({"wheel", t, SOD_MEAS_WHEEL});
  }
  return v;
}

uint64_t droppedOf(const SourceStats& st, const std::string& stream, const std::string& reason) {
  const auto s = st.streams.find(stream);
  if (s == st.streams.end()) return 0;
  const auto r = s->second.dropped.find(reason);
  return r == s->second.dropped.end() ? 0 : r->second;
}
}  // namespace

// One IMU sample stamped 1e6 s ahead: dropped, counted on its stream, and every later wheel and
// IMU message is delivered (before, the jump moved the clock and every later one was dropped).
TEST(TimeSanity, OneSampleFarAheadIsDroppedAndDoesNotMoveTheClock) {
  SourceConfig cfg;
  auto items = imuAndWheel(0, 3000);
  items.insert(items.begin() + 200, {"imu", 1000000000LL});  // +1e6 s
  ScriptedSource s(cfg, {}, items);
  const auto t = drainMs(s);
  EXPECT_EQ(t.size(), items.size() - 1);
  EXPECT_TRUE(std::is_sorted(t.begin(), t.end()));
  EXPECT_LT(t.back(), 3000);
  EXPECT_EQ(s.stats().dropped_time_jump, 1u);
  EXPECT_EQ(s.stats().dropped_out_of_order, 0u);
  EXPECT_EQ(droppedOf(s.stats(), "imu", "time_jump"), 1u);
  EXPECT_EQ(s.stats().time_resets, 0u);
  expectStreamCountsAddUp(s.stats());
  bool logged = false;
  for (const auto& e : s.stats().events) logged |= e.find("dropped 1 imu") != std::string::npos;
  EXPECT_TRUE(logged);
}

// The same for a LiDAR cloud, a stream of its own, ahead and behind.
TEST(TimeSanity, OneCloudFarAheadOrBehindIsDroppedAndLaterCloudsArrive) {
  for (const int64_t bad_ms : {1000000000LL, -1000000000LL}) {
    SourceConfig cfg;
    std::vector<ScriptedSource::Item> items;
    for (int64_t t = 0; t < 5000; t += 10) {
      items.push_back({"imu", t});
      if (t % 100 == 0)
        items.push_back({"lidar", t == 1000 ? t + bad_ms : t, SOD_MEAS_POINT_CLOUD});
    }
    ScriptedSource s(cfg, {}, items);
    std::vector<std::string> sensors;
    drainMs(s, &sensors);
    EXPECT_EQ(std::count(sensors.begin(), sensors.end(), "lidar:0"), 49) << bad_ms;
    EXPECT_EQ(droppedOf(s.stats(), "lidar", "time_jump"), 1u) << bad_ms;
    EXPECT_EQ(s.stats().dropped_out_of_order, 0u);
    expectStreamCountsAddUp(s.stats());
  }
}

// Every stream jumps forward together (a recording paused, a clock reset): one reset event,
// and the input continues at the new times with nothing lost.
TEST(TimeSanity, WholeInputJumpingForwardIsOneResetAndContinues) {
  SourceConfig cfg;
  auto items = imuAndWheel(0, 2000);
  const auto later = imuAndWheel(500000, 502000);  // +500 s
  items.insert(items.end(), later.begin(), later.end());
  ScriptedSource s(cfg, {}, items);
  const auto t = drainMs(s);
  EXPECT_EQ(t.size(), items.size());
  EXPECT_TRUE(std::is_sorted(t.begin(), t.end()));
  EXPECT_EQ(s.stats().time_resets, 1u);
  EXPECT_EQ(s.stats().dropped_time_jump, 0u);
  expectStreamCountsAddUp(s.stats());
  bool logged = false;
  for (const auto& e : s.stats().events) logged |= e.find("input reset") != std::string::npos;
  EXPECT_TRUE(logged);
}

// Every stream jumps back together: a reset; the estimator cannot go back, so the input ends
// there, and what was held is counted as dropped after the reset.
TEST(TimeSanity, WholeInputJumpingBackIsOneResetAndEndsTheInput) {
  SourceConfig cfg;
  auto items = imuAndWheel(500000, 502000);
  const auto earlier = imuAndWheel(0, 2000);
  items.insert(items.end(), earlier.begin(), earlier.end());
  ScriptedSource s(cfg, {}, items);
  const auto t = drainMs(s);
  EXPECT_EQ(t.size(), 240u);  // the first 2 s: 200 IMU + 40 wheel
  EXPECT_EQ(t.back(), 501990);
  EXPECT_EQ(s.stats().time_resets, 1u);
  EXPECT_GT(droppedOf(s.stats(), "imu", "after_reset"), 0u);
  expectStreamCountsAddUp(s.stats());
}

// A stream that pauses while the others go on resumes unaffected, and 0 turns the check off.
TEST(TimeSanity, AStreamPausingAloneResumesAndZeroDisablesTheCheck) {
  SourceConfig cfg;
  std::vector<ScriptedSource::Item> items;
  for (int64_t t = 0; t < 60000; t += 10) {
    items.push_back({"imu", t});
    if (t % 100 == 0 && (t < 5000 || t > 45000))
      items.push_back({"lidar", t, SOD_MEAS_POINT_CLOUD});
  }
  ScriptedSource a(cfg, {}, items);
  EXPECT_EQ(drainMs(a).size(), items.size());
  EXPECT_EQ(a.stats().dropped_time_jump, 0u);
  expectStreamCountsAddUp(a.stats());

  cfg.max_time_jump_s = 0.0;
  auto bad = imuAndWheel(0, 3000);
  bad.insert(bad.begin() + 200, {"imu", 1000000000LL});
  ScriptedSource b(cfg, {}, bad);
  const auto t = drainMs(b);
  EXPECT_EQ(b.stats().dropped_time_jump, 0u);
  EXPECT_EQ(t.back(), 1000000000);  // delivered: the behaviour the check prevents
  expectStreamCountsAddUp(b.stats());
}

// Per-stream identity with every other drop reason: crop, out of order, unpaired stereo.
TEST(TimeSanity, StreamCountsAddUpWithEveryDropReason) {
  SourceConfig cfg;
  cfg.reorder_window_s = 0.05;
  cfg.duration_s = 0.5;
  cfg.stereo_pairs = {{"left", "right"}};
  ScriptedSource s(cfg, {},
                   {{"a", 100},
                    {"left", 110, SOD_MEAS_IMAGE},
                    {"right", 110, SOD_MEAS_IMAGE},
                    {"a", 300},
                    {"a", 400},
                    {"b", 150},                     // behind what was delivered: out of order
                    {"left", 320, SOD_MEAS_IMAGE},  // no partner
                    {"a", 900}});                   // after the crop
  drainMs(s);
  const SourceStats& st = s.stats();
  expectStreamCountsAddUp(st);
  EXPECT_EQ(st.streams.at("right").delivered, 1u);
  EXPECT_EQ(droppedOf(st, "b", "out_of_order"), 1u);
  EXPECT_EQ(droppedOf(st, "left", "unpaired_stereo"), 1u);
  EXPECT_EQ(droppedOf(st, "a", "outside_crop"), 1u);
}

// A caller that stops reading part-way (an interrupted run): what the reorder buffer held is
// counted as dropped ("stopped") on its stream, so read = delivered + dropped still holds, and
// the source delivers nothing more.
TEST(SourceStop, BufferedMeasurementsAreCountedAsStopped) {
  SourceConfig cfg;
  cfg.reorder_window_s = 0.1;
  ScriptedSource s(cfg, {}, imuAndWheel(0, 1000));
  Measurement m;
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(s.next(m));
  s.stop();
  EXPECT_FALSE(s.next(m));
  const SourceStats& st = s.stats();
  expectStreamCountsAddUp(st);
  EXPECT_EQ(st.delivered, 20u);
  EXPECT_GT(droppedOf(st, "imu", "stopped"), 0u);
  EXPECT_GT(droppedOf(st, "wheel", "stopped"), 0u);
  EXPECT_LT(st.streams.at("imu").read, 100u);  // the rest of the input is never read
}
