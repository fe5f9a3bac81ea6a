// Hostile and careless inputs against the superodom CLI (issue: hardening): each bad input gets
// one clear error or a counted, logged event, and the outputs that are written stay consistent.
// Bad inputs are built here: test plugins against the SDK, bags rewritten from simulated ones,
// files cut or flipped.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "core/io/rosbag_writer.h"
#include "core/io/source.h"
#include "report_checks.h"
#include "run_command.h"

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using Result = superodom::test::CommandResult;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kTestPlugins = std::string(SUPERODOM_BINARY_DIR) + "/lib/superodom/test_plugins";
const std::string kData = std::string(SUPERODOM_SOURCE_DIR) + "/../shared/data";

Result run(const std::string& args) {
  return superodom::test::runCommand("SUPERODOM_DATA='" + kData + "' " + kBin + " " + args);
}

std::string tempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("superodom_hardening_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

std::string writeFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// 12 s of the real EuRoC IMU with `plugins_json` (a JSON array body).
std::string eurocDeployment(const std::string& plugins_json) {
  return R"({
  "name": "hardening",
  "source": {"type": "euroc", "path": "${SUPERODOM_DATA}/euroc_v1_01_micro_kimera",
             "topics": {"imu0": "imu"}, "duration_s": 12},
  "imu": {"sensor": "imu",
          "noise": {"gyro_noise_density": 1.6968e-4, "acc_noise_density": 2.0e-3,
                    "gyro_random_walk": 1.9393e-5, "acc_random_walk": 3.0e-3}},
  "plugins": [)" +
         plugins_json + R"(]
})";
}

std::string zuptPlugin() {
  return R"({"name": "zupt", "library": ")" + kTestPlugins +
         R"(/libsuperodom_zupt.so", "inputs": ["imu"], "params": {}})";
}

// --- plugin text ------------------------------------------------------------------------------

// A plugin whose err buffers have no NUL and whose logs / health reasons are invalid UTF-8: the
// run reports its failures and writes a report.json that is valid JSON (it aborted before).
TEST(Hardening, PluginErrorTextWithoutNulOrValidUtf8ReachesTheReportSafely) {
  const std::string dir = tempDir("plugin_text");
  const std::string cfg =
      writeFile(dir, "d.json",
                eurocDeployment(zuptPlugin() + R"(, {"name": "text", "library": ")" + kTestPlugins +
                                R"(/libsuperodom_unterminated_text.so", "inputs": ["imu"]})"));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output.substr(0, 2000);
  const Json report = superodom::test::readReport(dir + "/out/report.json");
  const std::string text = report.dump();
  EXPECT_NE(text.find("measurement failed"), std::string::npos);
  EXPECT_NE(text.find("not NUL-terminated within 2048 bytes"), std::string::npos);

  // A create failure of the same kind is one bounded line naming the plugin.
  const std::string bad =
      writeFile(dir, "bad.json",
                eurocDeployment(R"({"name": "text", "library": ")" + kTestPlugins +
                                R"(/libsuperodom_unterminated_text.so", "inputs": ["imu"],
                          "params": {"fail": "create"}})"));
  const Result c = run("run " + bad + " --out " + dir + "/bad --quiet");
  EXPECT_NE(c.status, 0);
  EXPECT_NE(c.output.find("plugin 'text'"), std::string::npos) << c.output.substr(0, 500);
  EXPECT_NE(c.output.find("not NUL-terminated"), std::string::npos) << c.output.substr(0, 500);
  EXPECT_LT(c.output.size(), 8000u);
  EXPECT_FALSE(fs::exists(dir + "/bad/report.json"));
}

// --- factor bookkeeping -----------------------------------------------------------------------

std::string extremeFactorPlugin(const std::string& params) {
  return R"({"name": "extreme", "library": ")" + kTestPlugins +
         R"(/libsuperodom_extreme_factor.so", "inputs": ["imu"], "params": )" + params + "}";
}

// Factors whose t1 is 0.5 s ahead of the IMU sample that triggered them: the last 0.5 s of
// them end after the input. Each must still end accepted or rejected ("after_input_end").
TEST(Hardening, FactorsEndingAfterTheInputAreCountedAsRejected) {
  const std::string dir = tempDir("after_end");
  const std::string cfg =
      writeFile(dir, "d.json",
                eurocDeployment(zuptPlugin() + ", " + extremeFactorPlugin("{\"ahead_s\": 0.5}")));
  const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.status, 0) << r.output;
  const Json report = superodom::test::readReport(dir + "/out/report.json");
  EXPECT_EQ(superodom::test::expectFactorCountsAddUp(report), 2);
  const Json& c = report["factors"]["extreme"];
  EXPECT_GT(c["submitted"].get<int>(), 100) << c.dump();
  // 0.5 s at one factor per 0.1 s: the last 5 (or 4, depending on where the input ends).
  const int after_end = c["rejected_by_reason"].value("after_input_end", 0);
  EXPECT_GE(after_end, 4) << c.dump();
  EXPECT_LE(after_end, 6) << c.dump();
}

// Finite, SPD, absurd covariances are refused by the host's validation with a clear reason and
// never reach the solve (which aborted before, blaming the IMU factor).
TEST(Hardening, AbsurdCovariancesAreRejectedAsInvalid) {
  const std::string dir = tempDir("absurd_cov");
  for (const std::string var : {"1e-300", "1e300"}) {
    const std::string cfg = writeFile(
        dir, "d.json",
        eurocDeployment(zuptPlugin() + ", " + extremeFactorPlugin("{\"variance\": " + var + "}")));
    const Result r = run("run " + cfg + " --out " + dir + "/out --quiet");
    ASSERT_EQ(r.status, 0) << var << "\n" << r.output;
    const Json report = superodom::test::readReport(dir + "/out/report.json");
    superodom::test::expectFactorCountsAddUp(report);
    const Json& c = report["factors"]["extreme"];
    EXPECT_EQ(c["accepted"].get<int>(), 0) << c.dump();
    EXPECT_EQ(c["rejected_by_reason"].value("invalid", 0), c["submitted"].get<int>()) << c.dump();
    EXPECT_NE(report.dump().find("outside the physical range"), std::string::npos) << var;
  }
}

// The identity on real runs of the in-tree plugins: LiDAR + visual (sim_full) and wheel
// (sim_wheel) on one simulated drive. (The Husky drive's wheel run checks it in test_husky.)
TEST(Hardening, FactorCountsAddUpOnSimulatedRuns) {
  const std::string dir = tempDir("counts");
  const Result sim = run("simulate --scenario courtyard --duration 6 --seed 2 --no-gnss --out " +
                         dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
  int plugins = 0, streams = 0;
  for (const std::string cfg : {"sim_full", "sim_wheel"}) {
    const Result r = run("run " + std::string(SUPERODOM_SOURCE_DIR) + "/configs/" + cfg +
                         ".json --input " + dir + "/sim.bag --out " + dir + "/" + cfg + " --quiet");
    ASSERT_EQ(r.status, 0) << cfg << "\n" << r.output;
    const Json report = superodom::test::readReport(dir + "/" + cfg + "/report.json");
    plugins += superodom::test::expectFactorCountsAddUp(report);
    streams += superodom::test::expectStreamCountsAddUp(report);
  }
  EXPECT_EQ(plugins, 3);
  EXPECT_EQ(streams, 5);  // imu, lidar, camera (sim_full); imu, wheel (sim_wheel)
}

// --- time sanity in the source layer ---------------------------------------------------------

// Writes one measurement as the message type of its kind (the simulator's layout).
void writeAsItsKind(superodom::RosbagWriter& w, const std::string& topic,
                    const superodom::Measurement& m, sod_time_ns t) {
  switch (m.kind) {
    case SOD_MEAS_IMU:
      w.writeImu(topic, "imu", m.imu, t);
      break;
    case SOD_MEAS_POINT_CLOUD:
      w.writePointCloud(topic, "velodyne", m.cloud, t);
      break;
    case SOD_MEAS_WHEEL: {
      std::array<double, 36> cov;
      std::copy(m.wheel.covariance, m.wheel.covariance + 36, cov.begin());
      w.writeOdometry(
          topic, "odom", "base_link", Eigen::Vector3d::Zero(), Eigen::Quaterniond::Identity(),
          Eigen::Vector3d(m.wheel.linear[0], m.wheel.linear[1], m.wheel.linear[2]),
          Eigen::Vector3d(m.wheel.angular[0], m.wheel.angular[1], m.wheel.angular[2]), cov, t);
      break;
    }
    default:
      FAIL() << "unexpected measurement kind " << m.kind;
  }
}

using MessageWriter = std::function<void(superodom::RosbagWriter&, const std::string& topic,
                                         const superodom::Measurement&, sod_time_ns t)>;

// Rewrites a simulated bag with the repository's bag writer, message by message at its original
// place in the file (record time = the original stamp, the sweep's end for a cloud);
// `stamp_of(kind, index_of_kind, t)` gives the header stamp to write and `write` the message.
void rewriteBag(const std::string& in, const std::string& out,
                const std::map<std::string, std::string>& topic_to_sensor,
                const std::function<sod_time_ns(uint32_t, size_t, sod_time_ns)>& stamp_of,
                const MessageWriter& write = writeAsItsKind) {
  superodom::SourceConfig cfg;
  cfg.type = "rosbag";
  cfg.path = in;
  cfg.topics = topic_to_sensor;
  auto src = superodom::makeSource(cfg, {});
  std::map<std::string, std::string> sensor_to_topic;
  for (const auto& [topic, sensor] : topic_to_sensor) sensor_to_topic[sensor] = topic;
  superodom::RosbagWriter w(out);
  std::map<uint32_t, size_t> count;
  superodom::Measurement m;
  while (src->next(m)) {
    const std::string& topic = sensor_to_topic.at(m.sensor);
    // A LiDAR driver publishes a sweep at its end, stamped at its start: record it then.
    sod_time_ns arrival = m.t;
    if (m.kind == SOD_MEAS_POINT_CLOUD && !m.cloud.time_offset.empty())
      arrival += *std::max_element(m.cloud.time_offset.begin(), m.cloud.time_offset.end());
    w.setRecordTime(arrival);
    write(w, topic, m, stamp_of(m.kind, count[m.kind]++, m.t));
  }
  w.close();
}

int lines(const std::string& path) {
  std::ifstream in(path);
  int n = 0;
  for (std::string l; std::getline(in, l);) n += !l.empty() && l[0] != '#';
  return n;
}

// The last row of a TUM file: t x y z.
std::array<double, 4> lastRow(const std::string& path) {
  std::ifstream in(path);
  std::string l, last;
  while (std::getline(in, l))
    if (!l.empty() && l[0] != '#') last = l;
  std::istringstream is(last);
  std::array<double, 4> r{};
  is >> r[0] >> r[1] >> r[2] >> r[3];
  return r;
}

constexpr sod_time_ns kMillionSeconds = 1000000LL * 1000000000LL;

// One IMU sample stamped +1e6 s in an IMU + wheel drive: it is dropped and counted, and the run
// matches the clean one (before: 29 keyframes instead of 378 and a last row at -1.5e12 m, since
// every later wheel message was "out of order").
TEST(Hardening, OneImuSampleStampedFarAheadDoesNotSilenceTheOtherStreams) {
  const std::string dir = tempDir("imu_jump");
  const Result sim =
      run("simulate --scenario courtyard --duration 10 --seed 3 --no-camera "
          "--no-lidar --no-gnss --out " +
          dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
  const std::map<std::string, std::string> topics = {{"/imu/data", "imu"},
                                                     {"/wheel/odom", "wheel"}};
  rewriteBag(dir + "/sim.bag", dir + "/clean.bag", topics,
             [](uint32_t, size_t, sod_time_ns t) { return t; });
  rewriteBag(dir + "/sim.bag", dir + "/jump.bag", topics,
             [](uint32_t kind, size_t i, sod_time_ns t) {
               return kind == SOD_MEAS_IMU && i == 1000 ? t + kMillionSeconds : t;
             });
  const std::string cfg = std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_wheel.json";
  for (const std::string name : {"clean", "jump"}) {
    const Result r = run("run " + cfg + " --input " + dir + "/" + name + ".bag --out " + dir + "/" +
                         name + " --quiet");
    ASSERT_EQ(r.status, 0) << name << "\n" << r.output;
  }
  const int clean_kf = lines(dir + "/clean/keyframes.tum");
  const int jump_kf = lines(dir + "/jump/keyframes.tum");
  EXPECT_GT(clean_kf, 50);
  EXPECT_GE(jump_kf, clean_kf - 2);
  const auto a = lastRow(dir + "/clean/trajectory.tum"), b = lastRow(dir + "/jump/trajectory.tum");
  EXPECT_NEAR(a[0], b[0], 0.01);  // same last time [s]
  EXPECT_LT(std::hypot(a[1] - b[1], a[2] - b[2], a[3] - b[3]), 0.1);
  const Json report = superodom::test::readReport(dir + "/jump/report.json");
  EXPECT_EQ(report["source"]["dropped_out_of_order"].get<int>(), 0);
  EXPECT_NE(report["source"]["events"].dump().find("dropped 1 imu"), std::string::npos)
      << report["source"].dump();
  superodom::test::expectFactorCountsAddUp(report);
  // The bad stamp is counted on its stream, and every stream's counts add up.
  EXPECT_EQ(superodom::test::expectStreamCountsAddUp(report), 2);
  EXPECT_EQ(report["source"]["streams"]["imu"]["dropped_by_reason"].value("time_jump", 0), 1)
      << report["source"]["streams"].dump();
  EXPECT_EQ(report["source"]["dropped_time_jump"].get<int>(), 1);
  const Json clean = superodom::test::readReport(dir + "/clean/report.json");
  EXPECT_EQ(superodom::test::expectStreamCountsAddUp(clean), 2);
  EXPECT_EQ(clean["source"]["streams"]["imu"]["read"], report["source"]["streams"]["imu"]["read"]);
  EXPECT_EQ(clean["source"]["streams"]["imu"]["dropped"].get<int>(), 0);
}

// One LiDAR cloud stamped +1e6 s: dropped, and the later clouds are all registered (before,
// every later cloud was dropped).
TEST(Hardening, OneCloudStampedFarAheadDoesNotDropTheLaterClouds) {
  const std::string dir = tempDir("cloud_jump");
  const Result sim =
      run("simulate --scenario courtyard --duration 8 --seed 1 --no-camera "
          "--no-wheel --no-gnss --out " +
          dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
  const std::map<std::string, std::string> topics = {{"/imu/data", "imu"},
                                                     {"/velodyne_points", "lidar"}};
  rewriteBag(dir + "/sim.bag", dir + "/clean.bag", topics,
             [](uint32_t, size_t, sod_time_ns t) { return t; });
  rewriteBag(dir + "/sim.bag", dir + "/jump.bag", topics,
             [](uint32_t kind, size_t i, sod_time_ns t) {
               return kind == SOD_MEAS_POINT_CLOUD && i == 30 ? t + kMillionSeconds : t;
             });
  const std::string cfg = std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_lio.json";
  int accepted[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    const std::string name = k ? "jump" : "clean";
    const Result r = run("run " + cfg + " --input " + dir + "/" + name + ".bag --out " + dir + "/" +
                         name + " --quiet");
    ASSERT_EQ(r.status, 0) << name << "\n" << r.output;
    const Json report = superodom::test::readReport(dir + "/" + name + "/report.json");
    superodom::test::expectFactorCountsAddUp(report);
    EXPECT_EQ(superodom::test::expectStreamCountsAddUp(report), 2);
    EXPECT_EQ(report["source"]["streams"]["lidar"]["dropped_by_reason"].value("time_jump", 0), k)
        << report["source"]["streams"].dump();
    accepted[k] = report["factors"]["lio"]["accepted"].get<int>();
    if (k) {
      EXPECT_EQ(report["source"]["dropped_out_of_order"].get<int>(), 0);
      EXPECT_NE(report["source"]["events"].dump().find("dropped 1 lidar"), std::string::npos)
          << report["source"].dump();
    }
  }
  EXPECT_GT(accepted[0], 50);
  EXPECT_GE(accepted[1], accepted[0] - 3);
}

// --- inputs of the wrong type --------------------------------------------------------------

sod_time_ns sameStamp(uint32_t, size_t, sod_time_ns t) { return t; }

// A simulated IMU + wheel drive (8 s) in `dir`/sim.bag.
void simulateWheelDrive(const std::string& dir) {
  const Result sim =
      run("simulate --scenario courtyard --duration 8 --seed 3 --no-camera --no-lidar "
          "--no-gnss --out " +
          dir + "/sim.bag --gt " + dir + "/gt.tum");
  ASSERT_EQ(sim.status, 0) << sim.output;
}

const std::map<std::string, std::string> kWheelTopics = {{"/imu/data", "imu"},
                                                         {"/wheel/odom", "wheel"}};

// sensor_msgs/Imu on the wheel topic: the run ended with exit 0, the wheel plugin received
// nothing and the position stayed 0. Now one error names the topic, its type and what the
// wheel plugin takes, before anything runs.
TEST(Hardening, ImuMessagesOnTheWheelTopicAreOneClearError) {
  const std::string dir = tempDir("imu_on_wheel");
  simulateWheelDrive(dir);
  rewriteBag(dir + "/sim.bag", dir + "/bad.bag", kWheelTopics, sameStamp,
             [](superodom::RosbagWriter& w, const std::string& topic,
                const superodom::Measurement& m, sod_time_ns t) {
               if (m.kind != SOD_MEAS_WHEEL) return writeAsItsKind(w, topic, m, t);
               superodom::ImuData imu{};
               std::copy(m.wheel.angular, m.wheel.angular + 3, imu.gyro);
               w.writeImu(topic, "base_link", imu, t);
             });
  const std::string cfg = std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_wheel.json";
  const Result r = run("run " + cfg + " --input " + dir + "/bad.bag --out " + dir + "/out --quiet");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("topic /wheel/odom (sensor 'wheel') carries sensor_msgs/Imu, which "
                          "reaches no plugin: plugin 'wheel' consumes wheel; expected "
                          "nav_msgs/Odometry or geometry_msgs/TwistStamped"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir + "/out/report.json"));
}

// sensor_msgs/NavSatFix on the IMU topic: the run said only "no usable IMU start". Now the
// error names the topic, its type and sensor_msgs/Imu.
TEST(Hardening, NavSatFixOnTheImuTopicIsOneClearError) {
  const std::string dir = tempDir("fix_on_imu");
  simulateWheelDrive(dir);
  rewriteBag(dir + "/sim.bag", dir + "/bad.bag", kWheelTopics, sameStamp,
             [](superodom::RosbagWriter& w, const std::string& topic,
                const superodom::Measurement& m, sod_time_ns t) {
               if (m.kind != SOD_MEAS_IMU) return writeAsItsKind(w, topic, m, t);
               superodom::GnssData fix{};
               fix.latitude_deg = 47.0;
               fix.longitude_deg = 8.0;
               w.writeNavSatFix(topic, "gps", fix, t);
             });
  const std::string cfg = std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_wheel.json";
  const Result r = run("run " + cfg + " --input " + dir + "/bad.bag --out " + dir + "/out --quiet");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("topic /imu/data (sensor 'imu') carries sensor_msgs/NavSatFix, but it "
                          "feeds the IMU (/imu/sensor): expected sensor_msgs/Imu"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir + "/out/report.json"));
}

}  // namespace
