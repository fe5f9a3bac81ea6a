// `superodom simulate --format mcap|db3` writes the recording of the ROS 1 bag as a ROS 2 bag,
// and every simulated deployment (sim_lio, sim_vio, sim_full, sim_wheel) gives byte-identical
// outputs on both forms of one simulation: the ROS 2 source hands the estimator the same
// Measurements as the ROS 1 source. Also the rosbag2 directory form (metadata.yaml, several
// splits), the sqlite3 storage, and the written bags read by the reader against what was
// simulated.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

#include "../cli/run_command.h"
#include "core/io/rosbag_source.h"
#include "core/io/source.h"
#include "core/ros2/mcap.h"
#include "core/ros2/rosbag2_reader.h"
#include "core/sim/bag_output.h"
#include "core/sim/simulator.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kConfigs = std::string(SUPERODOM_SOURCE_DIR) + "/configs";

// Per-process scratch (test cases run as parallel processes).
fs::path scratch() {
  static const fs::path d = [] {
    const fs::path p = fs::path(SUPERODOM_BINARY_DIR) / "test_scratch" /
                       ("ros2_sim_" + std::to_string(static_cast<long>(::getpid())));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
  }();
  return d;
}

test::CommandResult sh(const std::string& args) { return test::runCommand(kBin + " " + args); }

// One simulation (the courtyard walk: IMU, VLP-16, camera, wheels; 8 s, seed 1) written in every
// form at once (the bag sinks of `superodom simulate`), shared by the test processes of this
// build tree: made once, under a lock.
struct Tee : sim::SimSink {
  std::vector<sim::BagSink*> sinks;
  void onStart(const sim::SimulationInfo& info) override {
    for (auto* s : sinks) s->onStart(info);
  }
  void onMeasurement(const Measurement& m, sod_time_ns arrival) override {
    for (auto* s : sinks) s->onMeasurement(m, arrival);
  }
  void onGroundTruth(const sim::GroundTruthSample& g) override {
    for (auto* s : sinks) s->onGroundTruth(g);
  }
};

const std::string& simulated(const std::string& form) {
  static const fs::path shared =
      fs::path(SUPERODOM_BINARY_DIR) / "test_scratch" / "ros2_sim_shared";
  const std::map<std::string, std::string> names = {
      {"bag", "sim.bag"}, {"mcap", "sim.mcap"}, {"db3", "sim.db3"}, {"dir", "sim_dir"}};
  static std::map<std::string, std::string> paths;
  if (paths.empty()) {
    fs::create_directories(shared);
    const int lock = ::open((shared / "lock").c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644);
    EXPECT_GE(lock, 0);
    ::flock(lock, LOCK_EX);
    if (!fs::exists(shared / "complete")) {
      sim::SimulateOptions o;
      o.scenario = "courtyard";
      o.duration_s = 8;
      o.seed = 1;
      o.enable_gnss = false;
      sim::BagSink bag((shared / "sim.bag").string());
      sim::BagSink mcap((shared / "sim.mcap").string(),
                        sim::resolveBagFormat("sim.mcap", "", "zstd", 0));
      sim::BagSink db3((shared / "sim.db3").string(), sim::resolveBagFormat("sim.db3", "", "", 0));
      // A rosbag2 directory with a split every 3 s: sim_dir/metadata.yaml, sim_dir_{0,1,2}.mcap.
      sim::BagSink dir((shared / "sim_dir").string(),
                       sim::resolveBagFormat("sim_dir", "mcap", "lz4", 3.0));
      Tee tee;
      tee.sinks = {&bag, &mcap, &db3, &dir};
      sim::simulate(o, tee);
      for (auto* s : tee.sinks) s->close();
      std::ofstream(shared / "complete") << "1\n";
    }
    ::flock(lock, LOCK_UN);
    ::close(lock);
    for (const auto& [f, name] : names) paths[f] = (shared / name).string();
  }
  return paths.at(form);
}

std::map<std::string, std::string> outputsOf(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name == "report.json") continue;  // wall-clock timings and the input's path
    std::ifstream in(e.path(), std::ios::binary);
    files[name] = std::string(std::istreambuf_iterator<char>(in), {});
  }
  return files;
}

std::map<std::string, std::string> runOn(const std::string& config, const std::string& form) {
  const fs::path out = scratch() / ("out_" + config + "_" + form);
  fs::remove_all(out);
  const auto r = sh("run " + kConfigs + "/" + config + ".json --quiet --input " + simulated(form) +
                    " --out " + out.string());
  EXPECT_EQ(r.status, 0) << r.output;
  return outputsOf(out);
}

void expectIdenticalOutputs(const std::string& config, const std::string& ros2_form) {
  const auto a = runOn(config, "bag");
  const auto b = runOn(config, ros2_form);
  ASSERT_TRUE(a.count("trajectory.tum")) << config;
  EXPECT_GT(a.at("trajectory.tum").size(), 1000u) << config;
  ASSERT_EQ(a.size(), b.size()) << config;
  for (const auto& [name, bytes] : a) {
    ASSERT_TRUE(b.count(name)) << config << ": " << name;
    EXPECT_TRUE(bytes == b.at(name)) << config << ": " << name << " differs between the ROS 1 "
                                     << "bag and the " << ros2_form << " form";
  }
}

}  // namespace

TEST(SimulateRos2, WritesTheSameRecordingAsTheRos1Bag) {
  // Same topics, types and counts in every form; the ROS 2 bags carry ROS 2 type names.
  const std::map<std::string, std::string> ros2_type = {
      {"/imu/data", "sensor_msgs/msg/Imu"},
      {"/velodyne_points", "sensor_msgs/msg/PointCloud2"},
      {"/camera/image_raw", "sensor_msgs/msg/Image"},
      {"/wheel/odom", "nav_msgs/msg/Odometry"},
      {"/ground_truth", "geometry_msgs/msg/PoseStamped"}};
  const auto ros1 = listBagTopics(simulated("bag"));
  ASSERT_EQ(ros1.size(), ros2_type.size());
  for (const std::string form : {"mcap", "db3", "dir"}) {
    ros2::Rosbag2Reader r(simulated(form));
    ASSERT_EQ(r.topics().size(), ros1.size()) << form;
    for (const auto& t1 : ros1) {
      const int k = r.topicIndex(t1.topic);
      ASSERT_GE(k, 0) << form << " " << t1.topic;
      EXPECT_EQ(r.topics()[k].type, ros2_type.at(t1.topic)) << form;
      EXPECT_EQ(r.topics()[k].messages, t1.messages) << form << " " << t1.topic;
    }
    EXPECT_EQ(r.files().size(), form == std::string("dir") ? 3u : 1u) << form;
    EXPECT_EQ(r.hasMetadata(), form == std::string("dir"));
    EXPECT_TRUE(r.notes().empty()) << form;
  }
  const auto mcap = ros2::McapReader::open(simulated("mcap"));
  EXPECT_TRUE(mcap->indexed());
  EXPECT_GT(mcap->chunkCount(), 3u);
  EXPECT_EQ(mcap->library(), "superodom");
  // No temporary file or directory is left beside the bags.
  for (const auto& e : fs::directory_iterator(fs::path(simulated("bag")).parent_path())) {
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
  }
}

TEST(SimulateRos2, SourcesDeliverIdenticalMeasurements) {
  SourceConfig ros1;
  ros1.type = "rosbag";
  ros1.path = simulated("bag");
  ros1.topics = {{"/imu/data", "imu"},
                 {"/velodyne_points", "lidar"},
                 {"/camera/image_raw", "camera"},
                 {"/wheel/odom", "wheel"}};
  for (const std::string form : {"mcap", "db3", "dir"}) {
    SourceConfig ros2 = ros1;
    ros2.type = "rosbag2";
    ros2.path = simulated(form);
    auto a = makeSource(ros1, {});
    auto b = makeSource(ros2, {});
    EXPECT_EQ(a->startTime(), b->startTime()) << form;
    EXPECT_EQ(a->endTime(), b->endTime()) << form;
    // The same time line, and per sensor the same measurements in the same order. Two sensors'
    // measurements stamped to the same nanosecond and received at the same time may come in
    // either order: rosbag_storage orders equal receive times its own way, the ROS 2 reader by
    // file position.
    std::vector<sod_time_ns> ta, tb;
    std::map<std::string, std::vector<Measurement>> sa, sb;
    Measurement ma, mb;
    while (a->next(ma)) {
      ta.push_back(ma.t);
      sa[ma.sensor].push_back(ma);
    }
    while (b->next(mb)) {
      tb.push_back(mb.t);
      sb[mb.sensor].push_back(mb);
    }
    EXPECT_EQ(ta, tb) << form;
    ASSERT_EQ(sa.size(), 4u);
    ASSERT_EQ(sb.size(), 4u);
    for (const auto& [sensor, va] : sa) {
      const auto& vb = sb[sensor];
      ASSERT_EQ(va.size(), vb.size()) << form << " " << sensor;
      for (size_t n = 0; n < va.size(); ++n) {
        const Measurement& x = va[n];
        const Measurement& y = vb[n];
        ASSERT_EQ(x.t, y.t) << form << " " << sensor << " " << n;
        ASSERT_EQ(x.kind, y.kind) << form << " " << sensor << " " << n;
        if (x.kind == SOD_MEAS_IMU) {
          ASSERT_EQ(0, std::memcmp(&x.imu, &y.imu, sizeof(x.imu))) << n;
        } else if (x.kind == SOD_MEAS_POINT_CLOUD) {
          ASSERT_EQ(x.cloud.xyz, y.cloud.xyz) << n;
          ASSERT_EQ(x.cloud.time_offset, y.cloud.time_offset) << n;
          ASSERT_EQ(x.cloud.ring, y.cloud.ring) << n;
          ASSERT_EQ(x.cloud.intensity, y.cloud.intensity) << n;
        } else if (x.kind == SOD_MEAS_IMAGE) {
          ASSERT_EQ(x.images.size(), 1u);
          ASSERT_EQ(x.images[0].data, y.images[0].data) << n;
          ASSERT_EQ(x.images[0].stride, y.images[0].stride) << n;
        } else if (x.kind == SOD_MEAS_WHEEL) {
          ASSERT_EQ(0, std::memcmp(x.wheel.linear, y.wheel.linear, sizeof(x.wheel.linear)));
          ASSERT_EQ(0, std::memcmp(x.wheel.angular, y.wheel.angular, sizeof(x.wheel.angular)));
          ASSERT_EQ(
              0, std::memcmp(x.wheel.covariance, y.wheel.covariance, sizeof(x.wheel.covariance)));
        } else {
          FAIL() << "unexpected kind " << x.kind;
        }
      }
    }
    EXPECT_GT(ta.size(), 3000u) << form;
    EXPECT_EQ(a->stats().delivered, b->stats().delivered) << form;
    EXPECT_EQ(b->stats().malformed, 0u) << form;

    // Ground truth is no sensor type: a generic payload at the receive time, in the bag's own
    // serialization.
    SourceConfig t1 = ros1, t2 = ros2;
    t1.topics = t2.topics = {{"/ground_truth", "truth"}};
    auto ga = makeSource(t1, {});
    auto gb = makeSource(t2, {});
    size_t k = 0;
    while (true) {
      const bool ha = ga->next(ma), hb = gb->next(mb);
      ASSERT_EQ(ha, hb) << form;
      if (!ha) break;
      ASSERT_EQ(ma.kind, SOD_MEAS_GENERIC);
      ASSERT_EQ(mb.kind, SOD_MEAS_GENERIC);
      ASSERT_EQ(ma.t, mb.t) << k;
      ASSERT_EQ(ma.generic.type_name, "geometry_msgs/PoseStamped");
      ASSERT_EQ(mb.generic.type_name, "geometry_msgs/msg/PoseStamped");
      ++k;
    }
    EXPECT_EQ(k, 3201u) << form;  // 8 s at 400 Hz, both ends
  }
}

TEST(SimulateRos2, SimLioOutputsAreByteIdentical) { expectIdenticalOutputs("sim_lio", "mcap"); }
TEST(SimulateRos2, SimVioOutputsAreByteIdentical) { expectIdenticalOutputs("sim_vio", "mcap"); }
TEST(SimulateRos2, SimFullOutputsAreByteIdentical) { expectIdenticalOutputs("sim_full", "mcap"); }
TEST(SimulateRos2, SimWheelOutputsAreByteIdentical) {
  expectIdenticalOutputs("sim_wheel", "mcap");
  expectIdenticalOutputs("sim_wheel", "db3");
  expectIdenticalOutputs("sim_wheel", "dir");
}
TEST(SimulateRos2, SimLioOnSqliteAndOnABagDirectory) {
  expectIdenticalOutputs("sim_lio", "db3");
  expectIdenticalOutputs("sim_lio", "dir");
}

// The Livox MID-360 form (`simulate --lidar mid360`: livox_ros_driver2/CustomMsg and the
// LiDAR's own 200 Hz IMU): configs/sim_mid360.json runs the LIO on it, byte-identically on the
// ROS 1 bag and the MCAP, within 1 cm ATE of the ground truth.
TEST(SimulateRos2, SimMid360LioOnBothFormsIsIdenticalAndAccurate) {
  const fs::path d = scratch() / "mid360";
  fs::create_directories(d);
  std::map<std::string, std::map<std::string, std::string>> outputs;
  for (const std::string bag : {"mid360.bag", "mid360.mcap"}) {
    auto r =
        sh("simulate --scenario courtyard --duration 8 --seed 5 --lidar mid360 --no-camera "
           "--no-wheel --no-gnss --out " +
           (d / bag).string() + " --gt " + (d / "gt.tum").string());
    ASSERT_EQ(r.status, 0) << r.output;
    const fs::path out = d / ("out_" + bag);
    r = sh("run " + kConfigs + "/sim_mid360.json --quiet --input " + (d / bag).string() +
           " --out " + out.string());
    ASSERT_EQ(r.status, 0) << r.output;
    outputs[bag] = outputsOf(out);
  }
  const auto& a = outputs["mid360.bag"];
  const auto& b = outputs["mid360.mcap"];
  ASSERT_TRUE(a.count("trajectory.tum"));
  EXPECT_GT(a.at("trajectory.tum").size(), 1000u);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, bytes] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    EXPECT_TRUE(bytes == b.at(name)) << name << " differs between the ROS 1 bag and the MCAP";
  }
  const auto e = sh("eval --json --est " + (d / "out_mid360.bag" / "trajectory.tum").string() +
                    " --gt " + (d / "gt.tum").string());
  ASSERT_EQ(e.status, 0) << e.output;
  // "translation_m": {... "rmse": X ...} of "ate".
  const size_t ate = e.output.find("\"ate\"");
  const size_t tr = e.output.find("\"translation_m\"", ate);
  const size_t rm = e.output.find("\"rmse\":", tr);
  ASSERT_TRUE(ate != std::string::npos && tr != std::string::npos && rm != std::string::npos)
      << e.output;
  const double rmse = std::stod(e.output.substr(rm + 7));
  EXPECT_LT(rmse, 0.01) << e.output;
  EXPECT_GT(rmse, 0.0);
}

TEST(SimulateRos2, TheCliWritesEachForm) {
  const fs::path d = scratch() / "cli";
  fs::create_directories(d);
  for (const std::string out : {"imu.mcap", "imu.db3", "imu_dir"}) {
    const auto r =
        sh("simulate --scenario courtyard --duration 2 --no-lidar --no-camera " +
           std::string(out == "imu_dir" ? "--format db3 " : "") + "--out " + (d / out).string());
    ASSERT_EQ(r.status, 0) << r.output;
    ros2::Rosbag2Reader bag((d / out).string());
    const int k = bag.topicIndex("/imu/data");
    ASSERT_GE(k, 0);
    EXPECT_EQ(bag.topics()[k].messages, 801u) << out;
    EXPECT_EQ(bag.hasMetadata(), out == "imu_dir");
  }
  EXPECT_TRUE(fs::is_regular_file(d / "imu_dir" / "imu_dir_0.db3"));
}

TEST(SimulateRos2, ContradictoryFormatsAreRefusedBeforeAnyFileIsWritten) {
  const fs::path d = scratch() / "refused";
  fs::create_directories(d);
  auto r = sh("simulate --scenario courtyard --duration 2 --format bag --out " +
              (d / "x.mcap").string());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("--format bag does not write"), std::string::npos) << r.output;
  r = sh("simulate --scenario courtyard --duration 2 --split-duration 1 --out " +
         (d / "x.mcap").string());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("--split-duration needs a bag directory"), std::string::npos) << r.output;
  r = sh("simulate --scenario courtyard --duration 2 --compression lz4 --out " +
         (d / "x.db3").string());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("--compression applies to --format mcap only"), std::string::npos);
  EXPECT_TRUE(fs::is_empty(d));
}
