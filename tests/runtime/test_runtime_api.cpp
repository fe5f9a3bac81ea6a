// The public embedding API (superodom/runtime.hpp) against `superodom run`: the same bag pushed
// through the API gives byte-identical output files, the callbacks see exactly what the files
// hold, products arrive, real-time pushes from several threads work, and misuse is one clear
// error.
#include <superodom/runtime.hpp>

#include "core/config/deployment.h"
#include "core/io/measurement.h"
#include "core/io/source.h"
#include "tests/cli/run_command.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

namespace superodom {
namespace {

namespace fs = std::filesystem;
using runtime::Pipeline;
using test::runCommand;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kSrc = SUPERODOM_SOURCE_DIR;

std::string readFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

size_t dataLines(const std::string& text) {
  size_t n = 0;
  std::stringstream ss(text);
  std::string line;
  while (std::getline(ss, line))
    if (!line.empty() && line[0] != '#') ++n;
  return n;
}

// One simulated LiDAR + camera bag and `superodom run` outputs of sim_lio and sim_full on it,
// shared by the tests (simulating and running once keeps the suite fast).
class RuntimeApi : public ::testing::Test {
 protected:
  // The bag and the reference runs are made once per build tree and shared by every test
  // process (ctest runs each test on its own): built in a private directory and renamed into
  // place, so concurrent processes never see a half-made one.
  static void SetUpTestSuite() {
    data_ = new fs::path(fs::path(SUPERODOM_BINARY_DIR) / "test_data" / "runtime_api_v1");
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("superodom_runtime_api_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    if (fs::exists(*data_ / "complete")) return;
    const fs::path tmp = data_->string() + ".tmp." + std::to_string(::getpid());
    fs::create_directories(tmp);
    const auto sim = runCommand(kBin + " simulate --scenario courtyard --duration 6 --seed 3 --out " +
                                (tmp / "courtyard.bag").string() + " --gt " +
                                (tmp / "gt.tum").string() + " --no-gnss --no-wheel");
    ASSERT_EQ(sim.status, 0) << sim.output;
    for (const std::string c : {"sim_lio", "sim_full"}) {
      const auto run = runCommand(kBin + " run " + kSrc + "/configs/" + c + ".json --input " +
                                  (tmp / "courtyard.bag").string() + " --out " +
                                  (tmp / ("run_" + c)).string());
      ASSERT_EQ(run.status, 0) << run.output;
    }
    std::ofstream(tmp / "complete") << "ok\n";
    std::error_code ec;
    fs::rename(tmp, *data_, ec);  // fails when another process was first: use theirs
    if (ec) fs::remove_all(tmp, ec);
    ASSERT_TRUE(fs::exists(*data_ / "complete"));
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*dir_, ec);
    delete dir_;
    delete data_;
  }
  static std::string bag() { return (*data_ / "courtyard.bag").string(); }
  static fs::path reference(const std::string& c) { return *data_ / ("run_" + c); }
  static std::string config(const std::string& c) { return kSrc + "/configs/" + c + ".json"; }

  // Pushes the bag through `p` as a driver would: the core's own bag source reads it (with the
  // deployment's time offsets, so the stream is in host-time order as `superodom run` sees it),
  // and each message goes in with the offset taken off again, since the API applies it.
  static void pushBag(const std::string& deployment, Pipeline& p) {
    Deployment d = loadDeployment(deployment);
    d.source.path = bag();
    std::map<std::string, double> offsets;
    offsets[d.imu.sensor] = d.imu.time_offset_s;
    for (const auto& [name, s] : d.sensors) offsets[name] = s.time_offset_s;
    auto source = makeSource(d.source, offsets);
    Measurement m;
    while (source->next(m)) {
      m.t -= static_cast<sod_time_ns>(std::llround(offsets[m.sensor] * 1e9));
      MeasurementView view(m);
      p.push(*view.get());
    }
  }

  static fs::path* dir_;   // this process's outputs
  static fs::path* data_;  // the shared bag and reference runs
};
fs::path* RuntimeApi::dir_ = nullptr;
fs::path* RuntimeApi::data_ = nullptr;

TEST_F(RuntimeApi, ReplayThroughTheApiEqualsSuperodomRunByteForByte) {
  for (const std::string c : {"sim_lio", "sim_full"}) {
    runtime::Options opt;
    opt.write_outputs = true;
    opt.output_directory = (*dir_ / ("api_" + c)).string();
    auto p = Pipeline::fromFile(config(c), opt);
    uint64_t states = 0, keyframes = 0;
    std::vector<runtime::Keyframe> kfs;
    p->onImuState([&](const runtime::ImuState&) { ++states; });
    p->onKeyframe([&](const runtime::Keyframe& k) {
      EXPECT_EQ(k.index, keyframes);
      ++keyframes;
      kfs.push_back(k);
    });
    p->start();
    pushBag(config(c), *p);
    p->writeOutputs();
    const fs::path a = reference(c), b = opt.output_directory;
    for (const std::string f :
         {"trajectory.tum", "trajectory_sd.csv", "keyframes.tum", "keyframes.csv"})
      EXPECT_EQ(readFile(a / f), readFile(b / f)) << c << ": " << f << " differs";
    // The callbacks saw exactly the rows of the files.
    EXPECT_EQ(states, dataLines(readFile(b / "trajectory.tum"))) << c;
    EXPECT_EQ(keyframes, dataLines(readFile(b / "keyframes.tum"))) << c;
    EXPECT_EQ(keyframes, p->keyframeCount());
    ASSERT_GT(keyframes, 20u) << c;
    // The last keyframe's state is the one report.json's final_state names (to print precision).
    std::stringstream ss(readFile(b / "keyframes.tum"));
    std::string line, last;
    while (std::getline(ss, line))
      if (!line.empty() && line[0] != '#') last = line;
    double t, x, y, z;
    std::stringstream(last) >> t >> x >> y >> z;
    EXPECT_NEAR(kfs.back().state.p_W[0], x, 1e-6);
    EXPECT_NEAR(kfs.back().state.p_W[1], y, 1e-6);
    EXPECT_NEAR(kfs.back().state.p_W[2], z, 1e-6);
    EXPECT_NEAR(static_cast<double>(kfs.back().state.t) * 1e-9, t, 1e-6);
    // Marginal covariance: symmetric, positive diagonal.
    const double* P = kfs.back().state.covariance;
    for (int i = 0; i < 15; ++i) {
      EXPECT_GT(P[16 * i], 0.0);
      for (int j = 0; j < 15; ++j) EXPECT_DOUBLE_EQ(P[15 * i + j], P[15 * j + i]);
    }
    // Every submitted factor ended accepted or rejected by a reason.
    for (const auto& fc : p->factorCounts()) {
      uint64_t by_reason = 0;
      for (const auto& [reason, n] : fc.rejected_by_reason) by_reason += n;
      EXPECT_EQ(fc.submitted, fc.accepted + by_reason) << fc.plugin;
      EXPECT_GT(fc.accepted, 0u) << fc.plugin;
    }
  }
}

TEST_F(RuntimeApi, ProductsArriveWhenSomebodyConsumesThem) {
  auto p = Pipeline::fromFile(config("sim_lio"), {});
  std::map<std::string, int> count;
  std::map<std::string, std::string> frame;
  size_t scan_points = 0, map_points = 0;
  p->onProduct([&](const runtime::Product& r) {
    ++count[r.name];
    frame[r.name] = r.frame;
    EXPECT_EQ(r.plugin, "lio");
    EXPECT_EQ(r.xyz.size() % 3, 0u);
    for (float v : r.xyz) ASSERT_TRUE(std::isfinite(v));
    if (r.name == "registered_scan") scan_points = std::max(scan_points, r.xyz.size() / 3);
    if (r.name == "local_map") map_points = std::max(map_points, r.xyz.size() / 3);
  });
  p->start();
  pushBag(config("sim_lio"), *p);
  p->finish();
  // Every 10 Hz sweep of the 6 s bag as registered, in the body frame; the local map about
  // once per second of sweep time (local_map_period_s 1), in W, larger than one sweep.
  EXPECT_GE(count["registered_scan"], 55);
  EXPECT_EQ(frame["registered_scan"], "B");
  EXPECT_GE(count["local_map"], 5);
  EXPECT_LE(count["local_map"], 7);
  EXPECT_EQ(frame["local_map"], "W");
  EXPECT_GT(scan_points, 500u);
  EXPECT_GT(map_points, 2 * scan_points);
}

TEST_F(RuntimeApi, TheVisualPluginPublishesItsFeaturesWithDepth) {
  auto p = Pipeline::fromFile(config("sim_full"), {});
  int features = 0;
  size_t points = 0;
  p->onProduct([&](const runtime::Product& r) {
    if (r.name != "features") return;
    ++features;
    EXPECT_EQ(r.plugin, "vio");
    EXPECT_EQ(r.frame, "camera");  // C0 of the camera sensor at the frame's time
    for (size_t i = 2; i < r.xyz.size(); i += 3) EXPECT_GT(r.xyz[i], 0.0f);  // in front
    points += r.xyz.size() / 3;
  });
  p->start();
  pushBag(config("sim_full"), *p);
  p->finish();
  EXPECT_GT(features, 10);
  EXPECT_GT(points, 100u * features / 10);
}

TEST_F(RuntimeApi, PollingDeliversTheSameOutputsInOrder) {
  runtime::Options opt;
  auto p = Pipeline::fromFile(config("sim_lio"), opt);
  p->enablePolling(true);
  p->start();
  pushBag(config("sim_lio"), *p);
  p->finish();
  runtime::Keyframe k;
  uint64_t n = 0;
  while (p->pollKeyframe(&k)) EXPECT_EQ(k.index, n++);
  EXPECT_EQ(n, dataLines(readFile(reference("sim_lio") / "keyframes.tum")));
  runtime::ImuState s;
  sod_time_ns last = 0;
  uint64_t states = 0;
  while (p->pollImuState(&s)) {
    EXPECT_GT(s.t, last);
    last = s.t;
    ++states;
  }
  // Fewer than the queue's 4096: every state the run wrote.
  EXPECT_EQ(states, dataLines(readFile(reference("sim_lio") / "trajectory.tum")));
}

// Real time, as a live node runs it: the IMU on one thread, the other sensors on another.
// speedup 0: as fast as possible with backpressure (Options::rate 0); otherwise the input is
// paced at `speedup` times real time and the core thread steps behind the IMU.
// lidar_latency_s: how long after its stamp (in IMU time) a sweep arrives (a driver publishes a
// sweep after it has been recorded); camera frames arrive 30 ms after theirs. Returns the factor
// counts.
std::vector<runtime::FactorCounts> realTime(const std::string& config_name,
                                            const std::string& bag_path, double speedup,
                                            double lidar_latency_s) {
  // Read everything first, so the pushing threads only push.
  const std::string cfg = kSrc + "/configs/" + config_name + ".json";
  Deployment d = loadDeployment(cfg);
  d.source.path = bag_path;
  auto source = makeSource(d.source, {});
  std::vector<Measurement> imu;
  std::vector<std::pair<sod_time_ns, Measurement>> others;  // by arrival (IMU time)
  Measurement m;
  while (source->next(m)) {
    if (m.kind == SOD_MEAS_IMU) {
      imu.push_back(m);
    } else {
      const double latency = m.kind == SOD_MEAS_POINT_CLOUD ? lidar_latency_s : 0.03;
      others.emplace_back(m.t + static_cast<sod_time_ns>(latency * 1e9), m);
    }
  }
  std::stable_sort(others.begin(), others.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  EXPECT_GT(imu.size(), 2000u);
  EXPECT_GT(others.size(), 50u);

  runtime::Options opt;
  opt.mode = "realtime";
  opt.rate = speedup;
  auto p = Pipeline::fromFile(cfg, opt);
  std::atomic<uint64_t> states{0};
  std::atomic<int64_t> worst_order{0};
  sod_time_ns last_t = 0;
  p->onImuState([&](const runtime::ImuState& s) {
    if (s.t <= last_t) worst_order = 1;
    last_t = s.t;
    EXPECT_GT(s.arrival_steady_ns, 0);
    ++states;
  });
  p->start();
  // Each stream at the same real-time pace: the sensor thread pushes a measurement once the
  // IMU has reached its arrival time; the IMU thread never runs more than 50 ms ahead of the
  // arrivals pushed so far.
  std::atomic<sod_time_ns> imu_time{0};
  std::atomic<size_t> next{0};
  std::thread sensor_thread([&] {
    for (const auto& [arrival, x] : others) {
      while (imu_time.load() < arrival && imu_time.load() < imu.back().t)
        std::this_thread::yield();
      MeasurementView v(x);
      p->push(*v.get());
      ++next;
    }
  });
  const auto wall0 = std::chrono::steady_clock::now();
  for (const auto& s : imu) {
    if (speedup > 0)
      std::this_thread::sleep_until(
          wall0 + std::chrono::nanoseconds(
                      static_cast<int64_t>(static_cast<double>(s.t - imu.front().t) / speedup)));
    for (size_t k; (k = next.load()) < others.size() && others[k].first < s.t - 50'000'000;)
      std::this_thread::yield();
    p->pushImu("imu", s.t, s.imu.gyro, s.imu.acc);
    imu_time = s.t;
  }
  sensor_thread.join();
  p->finish();
  EXPECT_EQ(worst_order.load(), 0);
  EXPECT_GT(states.load(), imu.size() - 500);
  EXPECT_GT(p->keyframeCount(), 30u);
  return p->factorCounts();
}

std::string describe(const runtime::FactorCounts& fc) {
  std::string s = fc.plugin + ": " + std::to_string(fc.submitted) + " submitted, " +
                  std::to_string(fc.accepted) + " accepted;";
  for (const auto& [r, n] : fc.rejected_by_reason) s += " " + r + "=" + std::to_string(n);
  return s;
}

uint64_t late(const runtime::FactorCounts& fc) {
  for (const auto& [r, n] : fc.rejected_by_reason)
    if (r == "late") return n;
  return 0;
}

TEST_F(RuntimeApi, RealTimeWithBackpressureFromTwoThreads) {
  // Replay accepts 49 of the 59 LiDAR factors (8 before initialisation, 2 outside the window).
  for (const auto& fc : realTime("sim_lio", bag(), 0, 0.1)) {
    EXPECT_GE(fc.accepted, 45u) << describe(fc);
    EXPECT_EQ(late(fc), 0u) << describe(fc);
  }
}

// Paced, two plugins: the window does not commit past a measurement still pending or in a
// plugin's hands, nor closer to the IMU than a plugin's recent factors arrived, so sweeps that
// arrive 0.45 s after their stamp (beyond the 0.3 s commit lag, while the camera's factors
// already reach further) still get their factors in. (The VIO's own "late" rejections, one in
// replay too, are image-time factors whose t0 fell between two nodes once its neighbour moved
// onto the sweep stamps; no waiting helps those, so only the LiDAR's count is checked.) At 1x:
// faster, the two plugins and the solves need more than this 2-core machine has under load
// (sim_full replays at 0.7x real time there), and the core then steps behind the IMU in merged
// steps and skips what is too old (test_pipeline_realtime), which is not what this test is about.
TEST_F(RuntimeApi, RealTimePacedWithALateLidarLosesNoLidarFactor) {
  // Replay accepts 49 of the 59 LiDAR factors here.
  bool seen = false;
  for (const auto& fc : realTime("sim_full", bag(), 1, 0.45)) {
    if (fc.plugin != "lio") continue;
    seen = true;
    EXPECT_GE(fc.accepted, 45u) << describe(fc);
    EXPECT_EQ(late(fc), 0u) << describe(fc);
  }
  EXPECT_TRUE(seen);
}

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const runtime::Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(RuntimeApiErrors, MisuseIsOneClearError) {
  EXPECT_NE(errorOf([] { Pipeline::fromJson("{\"name\": ", {}); }).find("malformed JSON"),
            std::string::npos);
  EXPECT_NE(errorOf([] { Pipeline::fromFile("/nonexistent/deployment.json", {}); })
                .find("not found"),
            std::string::npos);
  std::string text = readFile(kSrc + "/configs/sim_lio.json");
  const std::string lib = "\"library\": \"lidar\"";
  ASSERT_NE(text.find(lib), std::string::npos);
  std::string unknown = text;
  unknown.replace(unknown.find(lib), lib.size(), "\"library\": \"no_such_plugin\"");
  EXPECT_NE(errorOf([&] { Pipeline::fromJson(unknown, {}); }).find("no_such_plugin"),
            std::string::npos);
  runtime::Options bad_mode;
  bad_mode.mode = "fast";
  EXPECT_NE(errorOf([&] { Pipeline::fromJson(text, bad_mode); }).find("Options::mode"),
            std::string::npos);
  auto p = Pipeline::fromJson(text, {});
  EXPECT_NE(errorOf([&] { p->writeOutputs(); }).find("write_outputs"), std::string::npos);
  p->start();
  sod_measurement m{};
  m.struct_size = sizeof(m);
  m.kind = SOD_MEAS_IMU;
  m.sensor = "imu";
  EXPECT_NE(errorOf([&] { p->push(m); }).find("payload"), std::string::npos);
  sod_imu_sample s{};
  m.payload = &s;
  m.kind = 1u << 20;
  EXPECT_NE(errorOf([&] { p->push(m); }).find("unknown measurement kind"), std::string::npos);
  EXPECT_EQ(runtime::abiVersion(), std::to_string(SOD_ABI_VERSION_MAJOR) + "." +
                                       std::to_string(SOD_ABI_VERSION_MINOR));
}

}  // namespace
}  // namespace superodom
