// `superodom ros2` against a ROS 2 peer over Cyclone DDS: the test's own publisher/recorder
// (ros2_peer, core/dds without rclcpp) replays a simulated bag into the node at 1x on the
// loopback interface, in a DDS domain nobody else in this machine uses at the time, and records
// the node's odometry, TF and diagnostics. Every process is started and stopped by the test.
//
// Environment (for the figures in docs/ros2.md; CI uses the defaults):
//   SUPERODOM_ROS2_SECONDS  seconds of simulation replayed in the main test (default 12)
//   SUPERODOM_ROS2_KEEP     keep the test's directory (its path is printed)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/dds/dds_transport.h"
#include "core/io/trajectory_io.h"
#include "tests/ros1/ros_harness.h"

namespace {

using json = nlohmann::json;
using superodom::test::Process;
using superodom::test::readText;
using superodom::test::waitFor;
namespace fs = std::filesystem;
namespace dds = superodom::dds;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kPeer = std::string(SUPERODOM_BINARY_DIR) + "/tests/ros2_peer";
const std::string kSrc = SUPERODOM_SOURCE_DIR;

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }
json readJson(const fs::path& p) { return json::parse(readText(p)); }
void writeJson(const fs::path& p, const json& j) { std::ofstream(p) << j.dump(2) << "\n"; }

double envNumber(const char* name, double fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::atof(v) : fallback;
}

// A DDS domain with no participant in it but the probe's own, which stays in it for the test's
// lifetime so that a parallel test probing the same id sees it and moves on.
class PrivateDomain {
 public:
  PrivateDomain() {
    for (uint32_t k = 0; k < 232; ++k) {
      const uint32_t id = 1 + (static_cast<uint32_t>(getpid()) * 7 + 31 * k) % 232;
      auto p = std::make_unique<dds::Participant>(id);
      const dds_entity_t r =
          dds_create_reader(p->handle(), DDS_BUILTIN_TOPIC_DCPSPARTICIPANT, nullptr, nullptr);
      // SPDP announces every participant within its first ~100 ms; 1.5 s covers a loaded host.
      std::this_thread::sleep_for(std::chrono::milliseconds(1500));
      void* samples[8] = {nullptr};
      dds_sample_info_t infos[8];
      const int n = dds_read(r, samples, infos, 8, 8);
      if (n > 0) dds_return_loan(r, samples, n);
      dds_delete(r);
      if (n == 1) {  // itself only
        id_ = id;
        probe_ = std::move(p);
        return;
      }
    }
    throw std::runtime_error("no free DDS domain");
  }
  uint32_t id() const { return id_; }

 private:
  uint32_t id_ = 0;
  std::unique_ptr<dds::Participant> probe_;
};

class LiveRos2Test : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string n = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    dir_ = fs::temp_directory_path() / ("superodom_ros2_" + n + "_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    domain_ = std::make_unique<PrivateDomain>();
    std::cout << "DDS domain " << domain_->id() << "\n";
    if (std::getenv("SUPERODOM_ROS2_KEEP")) std::cout << "test directory: " << dir_ << "\n";
  }
  void TearDown() override {
    procs_.clear();  // SIGKILLs whatever still runs
    if (HasFailure() || std::getenv("SUPERODOM_ROS2_KEEP")) {
      std::cout << "logs kept in " << dir_ << "\n";
    } else {
      fs::remove_all(dir_);
    }
  }

  std::shared_ptr<Process> start(const std::string& cmd, const std::string& tag) {
    auto p = std::make_shared<Process>(cmd, dir_ / (tag + ".log"));
    procs_.push_back(p);
    return p;
  }
  std::pair<int, std::string> run(const std::string& cmd, const std::string& tag,
                                  double timeout_s = 600) {
    auto p = start(cmd, tag);
    const int rc = p->wait(timeout_s);
    return {rc, p->output()};
  }
  std::pair<int, std::string> superodom(const std::string& args, const std::string& tag) {
    return run(kBin + " " + args, tag);
  }

  // configs/<name>.json with a live ROS 2 source on the same topics, in the test's domain.
  json liveDeployment(const std::string& name, const json& extra = json::object()) {
    json j = readJson(kSrc + "/configs/" + name + ".json");
    json src = {{"type", "ros2"},
                {"topics", j["source"]["topics"]},
                {"domain_id", domain_->id()},
                {"network_interface", "lo"}};
    for (auto& [k, v] : extra.items()) src[k] = v;
    j["source"] = src;
    return j;
  }
  fs::path simulate(double seconds) {
    const fs::path bag = dir_ / "sim.bag";
    const auto [rc, out] =
        superodom("simulate --scenario courtyard --duration " + std::to_string(seconds) +
                      " --seed 1 --no-gnss --no-wheel --no-camera --out " + q(bag),
                  "simulate");
    EXPECT_EQ(rc, 0) << out;
    return bag;
  }
  // Starts the node; returns once it subscribed (or fails the test).
  std::shared_ptr<Process> startNode(const json& cfg, const std::string& args = "") {
    writeJson(dir_ / "live.json", cfg);
    auto p =
        start(kBin + " ros2 " + q(dir_ / "live.json") + " --out " + q(dir_ / "live") + " " + args,
              "node");
    const bool up = waitFor(
        [&] { return !p->running() || p->output().find("subscribed to") != std::string::npos; },
        60);
    EXPECT_TRUE(up && p->running()) << p->output();
    return p;
  }
  // The peer: plays `bag` with `args`, records into dir/rec; returns its output.
  std::string play(const fs::path& bag, const std::string& args) {
    fs::create_directories(dir_ / "rec");
    const auto [rc, out] = run(kPeer + " --domain " + std::to_string(domain_->id()) + " --bag " +
                                   q(bag) + " --record " + q(dir_ / "rec") + " " + args,
                               "peer", 600);
    EXPECT_EQ(rc, 0) << out;
    return out;
  }
  int stopNode(const std::shared_ptr<Process>& node) {
    node->kill(SIGINT);
    return node->wait(120);
  }

  fs::path dir_;
  std::unique_ptr<PrivateDomain> domain_;
  std::vector<std::shared_ptr<Process>> procs_;
};

size_t countLines(const fs::path& p) {
  std::ifstream in(p);
  size_t n = 0;
  std::string l;
  while (std::getline(in, l))
    if (!l.empty() && l[0] != '#') ++n;
  return n;
}

size_t occurrences(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

std::vector<std::vector<std::string>> readCsv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(p);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string x;
    while (std::getline(ss, x, ',')) f.push_back(x);
    rows.push_back(f);
  }
  return rows;
}

// The odometry the recorder received, as a TUM trajectory (for `superodom eval`).
size_t odometryToTum(const fs::path& csv, const fs::path& tum) {
  std::ofstream out(tum);
  out.precision(17);
  size_t n = 0;
  for (const auto& f : readCsv(csv)) {
    if (f.size() < 12) continue;
    out << static_cast<double>(std::stoll(f[0])) * 1e-9;
    for (int i = 1; i <= 7; ++i) out << " " << f[i];
    out << "\n";
    ++n;
  }
  return n;
}

// ------------------------------------------------------------------ start-up errors

TEST(LiveRos2Startup, RefusesADeploymentWithoutALiveRos2Source) {
  const fs::path log =
      fs::temp_directory_path() / ("superodom_ros2_refuse_" + std::to_string(getpid()) + ".log");
  Process p(kBin + " ros2 " + kSrc + "/configs/sim_lio.json", log);
  EXPECT_EQ(p.wait(60), 1);
  EXPECT_NE(p.output().find("/source/type: is \"rosbag\"; superodom ros2 needs a live ROS 2 "
                            "source"),
            std::string::npos)
      << p.output();
  fs::remove(log);
}

// ------------------------------------------------------------------ live vs replay

TEST_F(LiveRos2Test, SimulatedBagAt1xMatchesReplayWithOdometryAtImuRate) {
  const double seconds = envNumber("SUPERODOM_ROS2_SECONDS", 12);
  const fs::path bag = simulate(seconds);
  // Both inputs reliable through the deployment's QoS override: the comparison with the replay
  // is about the node, not about what best effort loses on a loaded host (ROS 2's default
  // sensor-data QoS is best effort; the other tests run on it).
  const json qos = {{"/imu/data", {{"reliability", "reliable"}, {"depth", 100}}},
                    {"/velodyne_points", {{"reliability", "reliable"}, {"depth", 10}}}};
  // --wait-for-plugins: each IMU sample waits for the plugins' factors and the core solves
  // after every sample, as `superodom run` does, so the comparison does not depend on how the
  // threads happened to interleave (docs/live.md).
  auto node = startNode(liveDeployment("sim_lio", {{"qos", qos}}), "--wait-for-plugins");
  const std::string peer = play(bag, "--publish /imu/data --publish /velodyne_points");
  std::cout << peer;
  ASSERT_EQ(stopNode(node), 0) << node->output();

  // `superodom run` of the same bag, and `eval` of the live keyframes against its keyframes.
  json replay = readJson(kSrc + "/configs/sim_lio.json");
  replay["source"]["path"] = bag.string();
  writeJson(dir_ / "replay.json", replay);
  const auto [rc, out] =
      superodom("run " + q(dir_ / "replay.json") + " --quiet --out " + q(dir_ / "replay"), "run");
  ASSERT_EQ(rc, 0) << out;
  auto eval = [&](const fs::path& est, const fs::path& gt, const std::string& tag) {
    const auto [erc, ev] = superodom(
        "eval --est " + q(est) + " --gt " + q(gt) + " --align none --max-time-diff 0.0001 --json",
        tag);
    EXPECT_EQ(erc, 0) << ev;
    return erc == 0 ? json::parse(ev) : json();
  };
  const json kf = eval(dir_ / "live/keyframes.tum", dir_ / "replay/keyframes.tum", "eval_kf");
  ASSERT_FALSE(kf.is_null());
  // What went over the wire: the recorder's odometry against the replay's IMU-rate trajectory.
  const size_t wire = odometryToTum(dir_ / "rec/odometry.csv", dir_ / "rec/odometry.tum");
  const json od = eval(dir_ / "rec/odometry.tum", dir_ / "replay/trajectory.tum", "eval_odom");
  ASSERT_FALSE(od.is_null());

  const json live = readJson(dir_ / "live/report.json")["live"];
  const size_t replay_kf = countLines(dir_ / "replay/keyframes.tum");
  const size_t live_states = countLines(dir_ / "live/trajectory.tum");
  const size_t replay_states = countLines(dir_ / "replay/trajectory.tum");
  const double kf_ate = kf["ate"]["translation_m"]["rmse"].get<double>();
  const double od_ate = od["ate"]["translation_m"]["rmse"].get<double>();
  std::cout << "sim_lio courtyard " << seconds << " s at 1x over DDS: live vs replay keyframe "
            << "ATE (no alignment) " << kf_ate * 1000 << " mm over " << kf["matched"] << " of "
            << replay_kf << " keyframes; odometry on the wire vs replay IMU-rate states "
            << od_ate * 1000 << " mm over " << od["matched"] << " of " << replay_states
            << "; odometry received " << wire << ", published " << live["odometry_published"]
            << "; IMU " << live["imu"]["received"] << " received\n"
            << "latency (IMU arrival -> odometry published): median "
            << live["latency_ms"]["median"] << " ms, p99 " << live["latency_ms"]["p99"]
            << " ms, max " << live["latency_ms"]["max"] << " ms over "
            << live["latency_ms"]["samples"] << " samples; in the IMU callback: median "
            << live["imu_callback_ms"]["median"] << " ms, p99 " << live["imu_callback_ms"]["p99"]
            << " ms\n";
  EXPECT_LE(kf_ate, 0.01);
  EXPECT_GE(kf["matched"].get<size_t>(), replay_kf * 95 / 100);
  EXPECT_LE(od_ate, 0.01);
  EXPECT_GE(od["matched"].get<size_t>(), replay_states * 95 / 100);

  // One odometry message per integrated IMU sample, all of them on the wire (reliable), at the
  // 400 Hz of the simulated IMU.
  EXPECT_EQ(live["odometry_published"].get<size_t>(), live_states);
  EXPECT_EQ(wire, live_states);
  EXPECT_NEAR(static_cast<double>(live_states), static_cast<double>(replay_states),
              0.002 * replay_states + 2);
  const auto rows = readCsv(dir_ / "rec/odometry.csv");
  ASSERT_GT(rows.size(), 100u);
  EXPECT_EQ(rows.front()[8] + ">" + rows.front()[9], "odom>base_link");
  EXPECT_GT(std::stod(rows.back()[10]), 0.0);  // pose covariance, x
  EXPECT_NEAR(static_cast<double>(std::stoll(rows[101][0]) - std::stoll(rows[1][0])) * 1e-9 / 100,
              1.0 / 400.0, 1e-6);
  // The latency figures the report must carry.
  EXPECT_EQ(live["latency_ms"]["samples"].get<size_t>(), live_states);
  EXPECT_GT(live["latency_ms"]["median"].get<double>(), 0.0);
  EXPECT_GE(live["latency_ms"]["p99"].get<double>(), live["latency_ms"]["median"].get<double>());
  EXPECT_EQ(live["imu"]["dropped_out_of_order"], 0);
  EXPECT_EQ(live["inputs"]["lidar"]["dropped_queue_full"], 0);
  EXPECT_GT(live["inputs"]["lidar"]["pushed"].get<int>(), 9 * seconds);

  // TF: odom -> base_link at IMU rate; the static body -> lidar transform, transient local.
  const json counts = readJson(dir_ / "rec/counts.json");
  std::cout << "recorded: " << counts.dump() << "\n";
  EXPECT_EQ(counts["tf"].get<size_t>(), live_states);
  const auto statics = readCsv(dir_ / "rec/tf_static.csv");
  ASSERT_FALSE(statics.empty());
  EXPECT_EQ(statics.front()[1] + ">" + statics.front()[2], "base_link>lidar");
  EXPECT_GT(counts["path"].get<int>(), 0);
  EXPECT_GT(counts["diagnostics"].get<int>(), 3);
}

// ------------------------------------------------------------------ bad input

TEST_F(LiveRos2Test, WrongMessageTypeIsOneClearErrorNamingTopicAndBothTypes) {
  const fs::path bag = simulate(6);
  auto node = startNode(liveDeployment("sim_lio"));
  // The IMU's messages on the LiDAR's topic too: a sensor_msgs/msg/Imu writer on
  // rt/velodyne_points, which no PointCloud2 reader ever matches.
  play(bag,
       "--publish /imu/data --publish /imu/data=/velodyne_points --wait-for /imu/data "
       "--duration 4");
  ASSERT_EQ(stopNode(node), 0) << node->output();
  const std::string log = node->output();
  const std::string error =
      "error: topic /velodyne_points has type sensor_msgs/msg/Imu, expected "
      "sensor_msgs/msg/PointCloud2 (sensor 'lidar', published by ros2_peer (pid ";
  EXPECT_EQ(occurrences(log, error), 1u) << log;
  const json live = readJson(dir_ / "live/report.json")["live"];
  EXPECT_EQ(live["inputs"]["lidar"]["wrong_type"], 1);  // one writer of the wrong type
  EXPECT_EQ(live["inputs"]["lidar"]["pushed"], 0);
  EXPECT_GT(live["odometry_published"].get<int>(), 1000);  // the IMU goes on
  bool failed = false;
  for (const auto& e : live["events"])
    failed |= e["module"] == "source/lidar" && e["state"] == "failed";
  EXPECT_TRUE(failed) << live["events"].dump();
}

TEST_F(LiveRos2Test, SensorWhosePublisherStopsGivesAHealthEventAndTheImuContinues) {
  const fs::path bag = simulate(10);
  const json qos = {{"/velodyne_points", {{"reliability", "reliable"}}}};
  auto node = startNode(liveDeployment("sim_lio", {{"qos", qos}}));
  // The LiDAR's publisher leaves 4 s into the 10 s.
  play(bag, "--publish /imu/data --publish /velodyne_points --stop /velodyne_points:4");
  ASSERT_EQ(stopNode(node), 0) << node->output();
  EXPECT_NE(node->output().find("source/lidar degraded: no message on /velodyne_points for"),
            std::string::npos)
      << node->output();
  const json live = readJson(dir_ / "live/report.json")["live"];
  bool in_report = false;
  for (const auto& e : live["events"])
    in_report |= e["module"] == "source/lidar" && e["state"] == "degraded";
  EXPECT_TRUE(in_report) << live["events"].dump();
  // On /diagnostics: the input's status at WARN.
  bool warned = false;
  std::ifstream diag(dir_ / "rec/diagnostics.jsonl");
  std::string line;
  while (std::getline(diag, line))
    for (const auto& s : json::parse(line))
      warned |= s["name"] == "superodom: input lidar" && s["level"] == 1;
  EXPECT_TRUE(warned);
  // Odometry continues on the IMU to the end.
  const auto rows = readCsv(dir_ / "rec/odometry.csv");
  ASSERT_GT(rows.size(), 100u);
  const double span =
      static_cast<double>(std::stoll(rows.back()[0]) - std::stoll(rows.front()[0])) * 1e-9;
  EXPECT_GT(span, 8.5);
  EXPECT_EQ(rows.size(), countLines(dir_ / "live/trajectory.tum"));
}

TEST_F(LiveRos2Test, IncompatibleQosIsAFailedEventNamingBothSides) {
  const fs::path bag = simulate(4);
  // The IMU subscribed transient local: the peer's volatile writer can never serve it.
  const json qos = {{"/imu/data", {{"durability", "transient_local"}}}};
  auto node = startNode(liveDeployment("sim_lio", {{"qos", qos}}));
  play(bag, "--publish /imu/data --wait-for /nothing --duration 1 --linger 1");
  ASSERT_EQ(stopNode(node), 0) << node->output();
  EXPECT_NE(node->output().find("source/imu failed: topic /imu/data is published reliable, "
                                "volatile by ros2_peer (pid "),
            std::string::npos)
      << node->output();
  EXPECT_NE(node->output().find("the subscription asks best effort, transient local"),
            std::string::npos)
      << node->output();
  EXPECT_EQ(readJson(dir_ / "live/report.json")["live"]["imu"]["received"], 0);
}

}  // namespace
