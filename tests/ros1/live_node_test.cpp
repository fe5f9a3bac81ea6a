// `superodom ros` against a real ROS 1 graph: a private rosmaster on a free loopback port,
// `rosbag play --clock` of the real Husky drive and of a simulated LiDAR+camera bag, a rospy
// subscriber recording /odometry and /diagnostics. Every process is started and stopped by the
// test (ros_harness.h).
//
// Environment (for the measurements in docs/live.md; CI uses the defaults):
//   SUPERODOM_ROS_HUSKY_SECONDS  seconds of the Husky bag to play (default 120; 0 = all 395 s)
//   SUPERODOM_ROS_RATE           rosbag play rate of the Husky and simulated bags (default 1)
//   SUPERODOM_ROS_NODE_ARGS      arguments of `superodom ros` in the Husky test (default
//                                --wait-for-plugins; "" for the free-running real-time mode)
//   SUPERODOM_ROS_KEEP           keep the test's directory (its path is printed)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "core/io/trajectory_io.h"
#include "ros_harness.h"

namespace {

using json = nlohmann::json;
using superodom::test::Process;
using superodom::test::readText;
using superodom::test::RosWorld;
using superodom::test::waitFor;
namespace fs = std::filesystem;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kSrc = SUPERODOM_SOURCE_DIR;
const std::string kPy = "/usr/bin/python3";
const std::string kTools = kSrc + "/tests/ros1";

std::string dataDir() {
  const char* d = std::getenv("SUPERODOM_DATA");
  return d && *d ? d : kSrc + "/../shared/data";
}
std::string huskyBag() { return dataDir() + "/robot_localization_husky_test1/test1.bag"; }

double envNumber(const char* name, double fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::atof(v) : fallback;
}

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

json readJson(const fs::path& p) { return json::parse(readText(p)); }

void writeJson(const fs::path& p, const json& j) { std::ofstream(p) << j.dump(2) << "\n"; }

// configs/<name>.json with its source block swapped for a live one on the same topics.
json liveDeployment(const std::string& name, const json& extra_source = json::object()) {
  json j = readJson(kSrc + "/configs/" + name + ".json");
  json src = {{"type", "ros"}, {"topics", j["source"]["topics"]}, {"use_sim_time", true}};
  for (auto& [k, v] : extra_source.items()) src[k] = v;
  j["source"] = src;
  return j;
}

// The same deployment replayed from a bag file.
json replayDeployment(const std::string& name, const fs::path& bag) {
  json j = readJson(kSrc + "/configs/" + name + ".json");
  j["source"]["path"] = bag.string();
  return j;
}

class LiveNodeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string n = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    world_ = std::make_unique<RosWorld>(n);
    if (std::getenv("SUPERODOM_ROS_KEEP")) {
      world_->keep();
      std::cout << "test directory: " << world_->dir() << "\n";
    }
  }
  void TearDown() override {
    if (HasFailure()) {
      world_->keep();
      std::cout << "logs kept in " << world_->dir() << "\n";
    }
    world_.reset();
  }
  fs::path dir() const { return world_->dir(); }

  // Starts the node on `cfg`; returns once it subscribed (or fails the test).
  std::shared_ptr<Process> startNode(const json& cfg, const std::string& tag,
                                     const std::string& args = "") {
    const fs::path file = dir() / (tag + ".json");
    writeJson(file, cfg);
    auto p = world_->start(kBin + " ros " + q(file) + " " + args, tag);
    const bool up = waitFor(
        [&] { return !p->running() || p->output().find("subscribed to") != std::string::npos; },
        60);
    EXPECT_TRUE(up && p->running()) << p->output();
    return p;
  }
  std::shared_ptr<Process> startRecorder(const fs::path& out) {
    fs::create_directories(out);
    auto p = world_->start(kPy + " " + kTools + "/record_topics.py " + q(out), "recorder");
    EXPECT_TRUE(waitFor([&] { return p->output().find("ready") != std::string::npos; }, 30))
        << p->output();
    // rospy connects to the publishers asynchronously after "ready".
    std::this_thread::sleep_for(std::chrono::seconds(1));
    return p;
  }
  // rosbag play --clock of the topics the node subscribes to, once each has its subscriber.
  void play(const fs::path& bag, const std::vector<std::string>& topics, double rate = 1.0) {
    std::string t;
    for (const auto& s : topics) t += " " + s;
    const auto [rc, out] = world_->run("rosbag play --clock -q --wait-for-subscribers -r " +
                                           std::to_string(rate) + " " + q(bag) + " --topics" + t,
                                       "play_" + bag.stem().string(), 1200);
    ASSERT_EQ(rc, 0) << out;
  }
  // SIGINT, then the node's exit status.
  int stopNode(const std::shared_ptr<Process>& node, double timeout_s = 120) {
    node->kill(SIGINT);
    return node->wait(timeout_s);
  }
  // `superodom run` of the same bag and deployment, and `eval --json` of the live keyframes
  // (dir()/live) against its keyframes, without alignment.
  void replayAndCompare(const std::string& config, const fs::path& bag, json* eval) {
    writeJson(dir() / "replay.json", replayDeployment(config, bag));
    const auto [rc, out] = superodom(
        "run " + q(dir() / "replay.json") + " --quiet --out " + q(dir() / "replay"), "replay");
    ASSERT_EQ(rc, 0) << out;
    const auto [erc, ev] = superodom("eval --est " + q(dir() / "live/keyframes.tum") + " --gt " +
                                         q(dir() / "replay/keyframes.tum") +
                                         " --align none --max-time-diff 0.001 --json",
                                     "eval");
    ASSERT_EQ(erc, 0) << ev;
    *eval = json::parse(ev);
  }

  std::pair<int, std::string> superodom(const std::string& args, const std::string& tag) {
    return world_->run("SUPERODOM_DATA=" + q(dataDir()) + " " + kBin + " " + args, tag);
  }
  fs::path cropHusky(double seconds, const std::string& stop = "") {
    const fs::path out = dir() / ("husky_" + std::to_string(static_cast<int>(seconds)) + ".bag");
    const auto [rc, text] =
        world_->run(kPy + " " + kTools + "/make_bags.py crop " + q(huskyBag()) + " " + q(out) +
                        " " + std::to_string(seconds) + (stop.empty() ? "" : " --stop " + stop),
                    "crop");
    EXPECT_EQ(rc, 0) << text;
    return out;
  }

  std::unique_ptr<RosWorld> world_;
};

struct OdomLog {
  std::vector<int64_t> stamps;
  std::vector<std::string> frames;
};

OdomLog readOdometry(const fs::path& csv) {
  OdomLog o;
  std::ifstream in(csv);
  std::string line;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string f;
    std::vector<std::string> fields;
    while (std::getline(ss, f, ',')) fields.push_back(f);
    if (fields.size() < 13) continue;
    o.stamps.push_back(std::stoll(fields[0]));
    o.frames.push_back(fields[10] + ">" + fields[11]);
  }
  return o;
}

double medianInterval(std::vector<int64_t> t) {
  std::vector<double> d;
  for (size_t i = 1; i < t.size(); ++i) d.push_back(static_cast<double>(t[i] - t[i - 1]) * 1e-9);
  if (d.empty()) return 0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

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

// ------------------------------------------------------------------ start-up errors

TEST(LiveNodeStartup, RefusesADeploymentWithoutALiveSource) {
  RosWorld world("refuse", /*start_master=*/false);
  Process p("SUPERODOM_DATA=" + q(dataDir()) + " " + kBin + " ros " + kSrc + "/configs/husky.json",
            world.dir() / "node.log");
  EXPECT_EQ(p.wait(60), 1);
  EXPECT_NE(p.output().find("/source/type: is \"rosbag\"; superodom ros needs a live source"),
            std::string::npos)
      << p.output();
}

TEST(LiveNodeStartup, MasterUnreachableRetriesThenFailsAfterTheNamedTimeout) {
  // A world without a master: the port is free and nothing answers on it.
  RosWorld none("no_master", /*start_master=*/false);
  const fs::path cfg = none.dir() / "husky_live.json";
  writeJson(cfg, liveDeployment("husky"));
  const auto t0 = std::chrono::steady_clock::now();
  const auto [rc, out] = none.run(kBin + " ros " + q(cfg) + " --master-timeout 3", "node", 60);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(rc, 3) << out;
  const std::string uri = "http://127.0.0.1:" + std::to_string(none.port());
  EXPECT_NE(out.find("no ROS master at " + uri + " (ROS_MASTER_URI); retrying"), std::string::npos)
      << out;
  EXPECT_NE(out.find("error: no ROS master at " + uri + " after waiting 3.0 s"), std::string::npos)
      << out;
  EXPECT_GE(took, 3.0);
  EXPECT_LT(took, 20.0);
}

// ------------------------------------------------------------------ live vs replay

TEST_F(LiveNodeTest, HuskyLiveKeyframesMatchReplayAndOdometryRunsAtImuRate) {
  const double seconds = envNumber("SUPERODOM_ROS_HUSKY_SECONDS", 120);
  const double rate = envNumber("SUPERODOM_ROS_RATE", 1.0);
  const fs::path bag = seconds > 0 ? cropHusky(seconds) : fs::path(huskyBag());
  // --wait-for-plugins: the wheel plugin's factor for each message is in before the next IMU
  // sample is integrated and the core solves after every sample, as in `superodom run`, so the
  // comparison does not depend on how the threads happened to interleave (docs/live.md).
  const char* extra = std::getenv("SUPERODOM_ROS_NODE_ARGS");
  auto node =
      startNode(liveDeployment("husky"), "node",
                "--out " + q(dir() / "live") + " " + (extra ? extra : "--wait-for-plugins"));
  auto rec = startRecorder(dir() / "rec");
  play(bag, {"/imu/data", "/husky_velocity_controller/odom"}, rate);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_EQ(stopNode(node), 0) << node->output();
  rec->kill(SIGINT);
  ASSERT_EQ(rec->wait(30), 0) << rec->output();

  json e;
  ASSERT_NO_FATAL_FAILURE(replayAndCompare("husky", bag, &e));
  const double ate = e["ate"]["translation_m"]["rmse"].get<double>();
  const size_t replay_kf = countLines(dir() / "replay/keyframes.tum");
  std::cout << "husky " << (seconds > 0 ? seconds : 395.0) << " s at " << rate
            << "x: live vs replay keyframe ATE (no alignment) " << ate * 1000 << " mm over "
            << e["matched"] << " of " << replay_kf << " keyframes\n";
  EXPECT_LE(ate, 0.01);
  EXPECT_GE(e["matched"].get<size_t>(), replay_kf * 95 / 100);

  // One odometry message per integrated IMU sample, at the IMU's rate.
  const OdomLog odom = readOdometry(dir() / "rec/odometry.csv");
  const json report = readJson(dir() / "live/report.json");
  const json& live = report["live"];
  const size_t live_states = countLines(dir() / "live/trajectory.tum");
  const size_t replay_states = countLines(dir() / "replay/trajectory.tum");
  std::cout << "odometry: " << odom.stamps.size() << " received, " << live["odometry_published"]
            << " published, " << live_states << " IMU-rate states (replay " << replay_states
            << "); IMU " << live["imu"]["received"] << " received\n"
            << "latency (IMU arrival -> odometry published): median "
            << live["latency_ms"]["median"] << " ms, p99 " << live["latency_ms"]["p99"]
            << " ms, max " << live["latency_ms"]["max"] << " ms over "
            << live["latency_ms"]["samples"] << " samples\n";
  EXPECT_EQ(live["odometry_published"].get<size_t>(), live_states);
  EXPECT_EQ(odom.stamps.size(), live_states);
  EXPECT_NEAR(static_cast<double>(live_states), static_cast<double>(replay_states),
              0.002 * replay_states + 2);
  const double imu_dt = medianInterval([&] {
    std::vector<int64_t> t;
    for (const auto& s : superodom::readTumTrajectory((dir() / "replay/trajectory.tum").string()))
      t.push_back(s.t);
    return t;
  }());
  EXPECT_NEAR(medianInterval(odom.stamps), imu_dt, 0.01 * imu_dt);
  ASSERT_FALSE(odom.frames.empty());
  EXPECT_EQ(odom.frames.front(), "odom>base_link");
  EXPECT_EQ(live["imu"]["dropped_duplicate"], 0);
  EXPECT_EQ(live["imu"]["dropped_out_of_order"], 0);
  EXPECT_EQ(live["latency_ms"]["samples"].get<size_t>(), live_states);
  EXPECT_GT(live["latency_ms"]["p99"].get<double>(), 0.0);
  for (const auto& [sensor, in] : live["inputs"].items())
    std::cout << "input " << sensor << ": " << in.dump() << "\n";
  EXPECT_EQ(live["inputs"]["wheel"]["dropped_queue_full"], 0);
}

TEST_F(LiveNodeTest, SimulatedLidarCameraBagAtImuRateWithProducts) {
  const fs::path bag = dir() / "sim.bag";
  const auto [src, sout] = superodom(
      "simulate --scenario courtyard --duration 12 --seed 1 "
      "--no-gnss --no-wheel --out " +
          q(bag),
      "simulate");
  ASSERT_EQ(src, 0) << sout;
  auto node = startNode(liveDeployment("sim_full"), "node", "--out " + q(dir() / "live"));
  auto rec = startRecorder(dir() / "rec");
  const double rate = envNumber("SUPERODOM_ROS_RATE", 1.0);
  play(bag, {"/imu/data", "/velodyne_points", "/camera/image_raw"}, rate);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_EQ(stopNode(node), 0) << node->output();
  rec->kill(SIGINT);
  ASSERT_EQ(rec->wait(30), 0) << rec->output();

  json e;
  ASSERT_NO_FATAL_FAILURE(replayAndCompare("sim_full", bag, &e));
  const OdomLog odom = readOdometry(dir() / "rec/odometry.csv");
  const json live = readJson(dir() / "live/report.json")["live"];
  const size_t live_states = countLines(dir() / "live/trajectory.tum");
  std::cout << "sim_full courtyard 12 s at " << rate
            << "x: live vs replay keyframe ATE (no alignment) "
            << e["ate"]["translation_m"]["rmse"].get<double>() * 1000 << " mm over " << e["matched"]
            << " keyframes; odometry " << odom.stamps.size() << " received, " << live_states
            << " IMU-rate states; latency median " << live["latency_ms"]["median"] << " ms, p99 "
            << live["latency_ms"]["p99"] << " ms; products " << live["products_published"] << "\n";
  EXPECT_EQ(odom.stamps.size(), live_states);
  EXPECT_NEAR(medianInterval(odom.stamps), 1.0 / 400.0, 0.01 / 400.0);  // the 400 Hz IMU
  EXPECT_EQ(live["imu"]["dropped_out_of_order"], 0);
  EXPECT_EQ(live["inputs"]["lidar"]["dropped_queue_full"], 0);
  EXPECT_EQ(live["inputs"]["camera"]["dropped_queue_full"], 0);
  EXPECT_GT(live["inputs"]["lidar"]["pushed"].get<int>(), 100);
  // The LiDAR plugin's products reached the subscriber as point clouds.
  const json counts = readJson(dir() / "rec/counts.json");
  std::cout << "products received: " << counts.dump() << "\n";
  EXPECT_GT(counts["registered_scan"].get<int>(), 50);
  EXPECT_GT(counts["registered_scan_points"].get<int>(), 1000);
  EXPECT_GT(counts["local_map"].get<int>(), 0);
  EXPECT_GT(counts["path"].get<int>(), 0);
  // Real-time mode: the plugins run on their own threads against wall time, so the live run
  // is not bit-identical to the replay; it stays within centimetres of it.
  EXPECT_LT(e["ate"]["translation_m"]["rmse"].get<double>(), 0.05);
}

// ------------------------------------------------------------------ bad input and faults

TEST_F(LiveNodeTest, WrongMessageTypeIsOneClearErrorNamingTopicAndBothTypes) {
  // The wheel sensor mapped to the GPS topic (sensor_msgs/NavSatFix).
  json cfg = liveDeployment("husky");
  cfg["source"]["topics"] = {{"/imu/data", "imu"}, {"/fix", "wheel"}};
  auto node = startNode(cfg, "node", "--out " + q(dir() / "live"));
  play(cropHusky(8), {"/imu/data", "/fix"});
  ASSERT_EQ(stopNode(node), 0) << node->output();
  const std::string log = node->output();
  const std::string error =
      "error: topic /fix has type sensor_msgs/NavSatFix, expected nav_msgs/Odometry or "
      "geometry_msgs/TwistStamped (sensor 'wheel'";
  EXPECT_EQ(occurrences(log, error), 1u) << log;
  const json live = readJson(dir() / "live/report.json")["live"];
  EXPECT_GT(live["inputs"]["wheel"]["wrong_type"].get<int>(), 5);
  EXPECT_EQ(live["inputs"]["wheel"]["pushed"], 0);
  EXPECT_GT(live["odometry_published"].get<int>(), 100);  // the IMU goes on
}

TEST_F(LiveNodeTest, SensorThatStopsGivesAHealthEventAndTheImuContinues) {
  // The wheel odometry stops 12 s into a 25 s drive.
  const fs::path bag = cropHusky(25, "/husky_velocity_controller/odom 12");
  auto node = startNode(liveDeployment("husky"), "node", "--out " + q(dir() / "live"));
  auto rec = startRecorder(dir() / "rec");
  play(bag, {"/imu/data", "/husky_velocity_controller/odom"});
  std::this_thread::sleep_for(std::chrono::seconds(1));
  ASSERT_EQ(stopNode(node), 0) << node->output();
  rec->kill(SIGINT);
  ASSERT_EQ(rec->wait(30), 0);
  EXPECT_NE(node->output().find("source/wheel degraded: no message on "
                                "/husky_velocity_controller/odom for"),
            std::string::npos)
      << node->output();
  // The event is in the report and on /diagnostics.
  const json live = readJson(dir() / "live/report.json")["live"];
  bool in_report = false;
  for (const auto& e : live["events"])
    in_report |= e["module"] == "source/wheel" && e["state"] == "degraded";
  EXPECT_TRUE(in_report) << live["events"].dump();
  const std::string diag = readText(dir() / "rec/diagnostics.jsonl");
  EXPECT_NE(diag.find("\"name\": \"superodom: input wheel\", \"level\": 1"), std::string::npos)
      << diag;
  // Odometry continues on the IMU to the end of the bag (the last IMU stamps).
  const OdomLog odom = readOdometry(dir() / "rec/odometry.csv");
  ASSERT_FALSE(odom.stamps.empty());
  const auto tum = superodom::readTumTrajectory((dir() / "live/trajectory.tum").string());
  ASSERT_FALSE(tum.empty());
  const double span = static_cast<double>(odom.stamps.back() - odom.stamps.front()) * 1e-9;
  EXPECT_GT(span, 20.0);
  EXPECT_EQ(odom.stamps.size(), tum.size());
}

TEST_F(LiveNodeTest, OutOfOrderAndDuplicateImuMessagesAreDroppedAndCounted) {
  const fs::path bag = dir() / "imu_faults.bag";
  const auto [rc, text] = world_->run(kPy + " " + kTools + "/make_bags.py imu-faults " +
                                          q(huskyBag()) + " " + q(bag) + " 16 /imu/data 3 4",
                                      "make_faults");
  ASSERT_EQ(rc, 0) << text;
  auto node = startNode(liveDeployment("husky"), "node", "--out " + q(dir() / "live"));
  play(bag, {"/imu/data", "/husky_velocity_controller/odom"});
  ASSERT_EQ(stopNode(node), 0) << node->output();
  const json imu = readJson(dir() / "live/report.json")["live"]["imu"];
  EXPECT_EQ(imu["dropped_duplicate"], 3) << imu.dump();
  EXPECT_EQ(imu["dropped_out_of_order"], 4) << imu.dump();
  EXPECT_EQ(imu["received"].get<int>() - imu["pushed"].get<int>(), 7) << imu.dump();
}

TEST_F(LiveNodeTest, ClockJumpingBackResetsThePipelineWithALoggedEvent) {
  const fs::path bag = cropHusky(10);
  auto node = startNode(liveDeployment("husky"), "node", "--out " + q(dir() / "live"));
  play(bag, {"/imu/data", "/husky_velocity_controller/odom"});
  play(bag, {"/imu/data", "/husky_velocity_controller/odom"});  // the bag again: time goes back
  ASSERT_EQ(stopNode(node), 0) << node->output();
  const std::string log = node->output();
  EXPECT_EQ(occurrences(log, "pipeline reset: "), 1u) << log;
  const json live = readJson(dir() / "live/report.json")["live"];
  EXPECT_EQ(live["resets"], 1);
  EXPECT_EQ(live["imu"]["dropped_out_of_order"], 0);
  // Both runs were integrated: about twice the IMU samples of one play.
  EXPECT_GT(live["imu"]["pushed"].get<int>(), 550);
}

// Every file under its final name in `out` is complete: report.json parses, each TUM line has
// its 8 numbers, each file ends with a newline. Hidden entries (an unpublished output set's
// partial directory, the publication marker) carry no final name.
void expectCompleteFiles(const fs::path& out) {
  if (!fs::exists(out)) return;
  for (const auto& f : fs::directory_iterator(out)) {
    const std::string name = f.path().filename().string();
    if (name[0] == '.') continue;
    const std::string text = readText(f.path());
    SCOPED_TRACE(f.path().string());
    ASSERT_FALSE(text.empty());
    EXPECT_EQ(text.back(), '\n');
    if (name == "report.json") {
      EXPECT_NO_THROW(json::parse(text));
    }
    if (f.path().extension() == ".tum") {
      std::istringstream in(text);
      std::string line;
      while (std::getline(in, line)) {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream ls(line);
        double v;
        int n = 0;
        while (ls >> v) ++n;
        EXPECT_EQ(n, 8) << line;
      }
    }
  }
}

// Every entry of `dir`: a file's content, or "<dir>" for a directory.
std::map<std::string, std::string> listing(const fs::path& dir) {
  std::map<std::string, std::string> m;
  for (const auto& e : fs::directory_iterator(dir))
    m[e.path().filename().string()] = e.is_directory() ? "<dir>" : readText(e.path());
  return m;
}

// SIGKILL while running and at points spread over the shutdown flush, into a directory holding
// a previous run's outputs: afterwards it holds the previous set untouched or the whole new set
// (or, killed during the few renames of the publication, a set marked incomplete), never a
// partial file under a final name; the next run into it removes what the killed node left.
TEST_F(LiveNodeTest, SigkillLeavesThePreviousOutputsOrTheWholeNewSet) {
  const fs::path bag = cropHusky(10);
  const json cfg = liveDeployment("husky");
  const std::vector<std::string> topics = {"/imu/data", "/husky_velocity_controller/odom"};
  // A clean SIGTERM first: how long the shutdown flush takes, and the previous outputs.
  auto node = startNode(cfg, "node_clean", "--out " + q(dir() / "out_clean"));
  play(bag, topics);
  const auto t0 = std::chrono::steady_clock::now();
  node->kill(SIGTERM);
  ASSERT_EQ(node->wait(60), 0) << node->output();
  const double flush_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  expectCompleteFiles(dir() / "out_clean");
  const auto previous = listing(dir() / "out_clean");
  ASSERT_TRUE(previous.count("report.json"));
  for (const auto& [name, text] : previous) EXPECT_NE(name[0], '.') << name;
  writeJson(dir() / "replay.json", replayDeployment("husky", bag));
  int kept = 0, replaced = 0;
  for (double frac : {-1.0, 0.3, 0.6, 0.8, 0.95}) {
    const fs::path out = dir() / ("out_" + std::to_string(static_cast<int>(frac * 100)));
    fs::copy(dir() / "out_clean", out, fs::copy_options::recursive);
    auto n = startNode(cfg, "node_" + out.filename().string(), "--out " + q(out));
    play(bag, topics);
    if (frac >= 0) {
      n->kill(SIGTERM);
      std::this_thread::sleep_for(std::chrono::duration<double>(frac * flush_s));
    }
    n->kill(SIGKILL);
    const int rc = n->wait(10);
    EXPECT_TRUE(rc == 128 + SIGKILL || (frac > 0 && rc == 0)) << rc;  // late: already done
    SCOPED_TRACE(out.string());
    expectCompleteFiles(out);
    auto now = listing(out);
    size_t partial = 0, partial_empty = 0;
    bool marked = false;
    for (auto it = now.begin(); it != now.end();) {
      if (it->first.rfind(".superodom-partial-", 0) == 0) {
        ++partial;
        partial_empty += fs::is_empty(out / it->first);
        it = now.erase(it);
      } else {
        marked |= it->first == ".superodom-committing";
        ++it;
      }
    }
    EXPECT_LE(partial, 1u);
    if (!marked) {
      if (now == previous) {
        ++kept;
        EXPECT_EQ(partial, 1u);  // the killed node's unpublished set
      } else {
        // Published before the kill: the whole new set, nothing of the old one (and, killed
        // between the marker's removal and its own, the emptied partial directory).
        ++replaced;
        EXPECT_EQ(partial, partial_empty);
        ASSERT_EQ(now.size(), previous.size());
        for (const auto& [name, text] : previous) EXPECT_TRUE(now.count(name)) << name;
        EXPECT_NE(now.at("report.json"), previous.at("report.json"));
      }
    }
    // The next run into the directory cleans up after the killed node.
    const auto [rrc, rout] =
        superodom("run " + q(dir() / "replay.json") + " --quiet --out " + q(out),
                  "replay_" + out.filename().string());
    ASSERT_EQ(rrc, 0) << rout;
    if (partial + marked > 0) {
      EXPECT_NE(rout.find("outputs: " + out.string()), std::string::npos) << rout;
    }
    for (const auto& e : fs::directory_iterator(out))
      EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  }
  EXPECT_GE(kept, 1);  // the kill while running
  std::cout << "shutdown flush " << flush_s * 1000 << " ms; previous set kept " << kept
            << "x, replaced whole " << replaced << "x\n";
}

}  // namespace
