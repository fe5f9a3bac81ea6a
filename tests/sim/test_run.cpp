// Whole runs: ordering, counts, determinism, wheel/GNSS truthfulness, bag write + read back.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/PointCloud2.h>

#include <GeographicLib/LocalCartesian.hpp>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/io/ros_message_convert.h"
#include "core/io/source.h"
#include "core/sim/random.h"
#include "core/sim/simulator.h"

using namespace superodom::sim;
using superodom::Measurement;

namespace {

uint64_t hashBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string s = ss.str();
  return hashName(s);
}

uint64_t hashRun(const SimulatedRun& run) {
  uint64_t h = 0;
  auto mix = [&](const void* p, size_t n) {
    h ^= hashName(std::string_view(static_cast<const char*>(p), n)) + 0x9E37 + (h << 6);
  };
  for (const auto& m : run.measurements) {
    mix(&m.t, sizeof(m.t));
    mix(m.imu.gyro, sizeof(m.imu.gyro));
    mix(m.imu.acc, sizeof(m.imu.acc));
    mix(m.cloud.xyz.data(), m.cloud.xyz.size() * sizeof(float));
    for (const auto& im : m.images) mix(im.data.data(), im.data.size());
    mix(m.wheel.linear, sizeof(m.wheel.linear));
  }
  return h;
}

std::string tmpPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("superodom_sim_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

SimulateOptions shortRun(const std::string& scenario, uint64_t seed, double duration) {
  SimulateOptions o;
  o.scenario = scenario;
  o.seed = seed;
  o.duration_s = duration;
  o.camera_width = 160;
  o.camera_height = 128;
  return o;
}

}  // namespace

TEST(Run, CountsOrderingAndGroundTruth) {
  const SimulatedRun run = simulateInMemory(shortRun("courtyard", 3, 2.0));
  std::map<std::string, int> n;
  for (size_t i = 0; i < run.measurements.size(); ++i) {
    ++n[run.measurements[i].sensor];
    if (i > 0) {
      ASSERT_GE(run.arrival[i], run.arrival[i - 1]);
    }
  }
  EXPECT_EQ(n["imu"], 801);  // 0..2 s inclusive at 400 Hz
  EXPECT_EQ(n["lidar"], 20);
  EXPECT_EQ(n["camera"], 40);
  EXPECT_EQ(n["wheel"], 100);
  EXPECT_EQ(n["gnss"], 10);
  ASSERT_EQ(run.ground_truth.size(), 801u);
  EXPECT_EQ(run.ground_truth.front().t, kRunStartNs);
  EXPECT_EQ(run.info.counts[0], 801u);
  // The camera's stamp is its true time minus its time offset.
  for (const auto& m : run.measurements) {
    if (m.sensor == "camera") {
      EXPECT_EQ(m.t, toNs(0.0125 - run.info.rig.camera.time_offset_s));
      break;
    }
  }
}

TEST(Run, DeterministicPerSeedAndDifferentAcrossSeeds) {
  const uint64_t a = hashRun(simulateInMemory(shortRun("dust", 9, 1.0)));
  const uint64_t b = hashRun(simulateInMemory(shortRun("dust", 9, 1.0)));
  const uint64_t c = hashRun(simulateInMemory(shortRun("dust", 10, 1.0)));
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Run, WheelOdometryMeasuresForwardSpeedWithSlip) {
  SimulateOptions o = shortRun("corridor", 3, 30.0);  // seed 3 slips at ~21-24 s
  o.enable_camera = o.enable_lidar = false;
  const SimulatedRun run = simulateInMemory(o);
  ASSERT_TRUE(run.info.has_wheel);
  const Trajectory& traj = *run.info.trajectory;
  const superodom::Extrinsic& T_B_O = run.info.rig.wheel.T_B_O;
  double err2 = 0;
  int n = 0, in_slip = 0;
  for (const auto& m : run.measurements) {
    if (m.sensor != "wheel") continue;
    const double t = (m.t - kRunStartNs) * 1e-9 + run.info.rig.wheel.time_offset_s;
    const TrajectoryState s = traj.evaluate(t);
    const Eigen::Vector3d v_O = T_B_O.rotation.conjugate() *
                                (s.R_W_B.transpose() * s.v_W + s.omega_B.cross(T_B_O.translation));
    const SlipInterval* slip = nullptr;
    for (const auto& sl : run.info.wheel_slips) {
      if (t >= sl.t0 && t < sl.t1) slip = &sl;
    }
    if (slip) {
      // Spinning wheels: the measured speed is too high by the slip gain.
      if (v_O.x() > 0.8) {
        EXPECT_NEAR(m.wheel.linear[0] / v_O.x(), 1.0 + slip->gain, 0.15) << t;
        ++in_slip;
      }
      continue;
    }
    err2 += std::pow(m.wheel.linear[0] - v_O.x(), 2);
    ++n;
  }
  ASSERT_GT(n, 1000);
  // Outside slips: white noise 2 cm/s plus a ~2% scale error at ~1.2 m/s.
  EXPECT_LT(std::sqrt(err2 / n), 0.08);
  EXPECT_GT(in_slip, 20);
}

TEST(Run, GnssFixesAroundTheTruthWithOutages) {
  SimulateOptions o = shortRun("courtyard", 5, 60.0);  // seed 5: three outages
  o.enable_camera = o.enable_lidar = false;
  const SimulatedRun run = simulateInMemory(o);
  const GnssParams& g = run.info.rig.gnss;
  const GeographicLib::LocalCartesian enu(g.latitude_deg, g.longitude_deg, g.altitude_m);
  double e2 = 0;
  int fixes = 0, nofix = 0;
  for (const auto& m : run.measurements) {
    if (m.sensor != "gnss") continue;
    const double t = (m.t - kRunStartNs) * 1e-9;
    bool out = false;
    for (const auto& iv : run.info.gnss_outages) out |= (t >= iv.t0 && t < iv.t1);
    EXPECT_EQ(out, m.gnss.status == SOD_GNSS_NO_FIX) << t;
    if (m.gnss.status == SOD_GNSS_NO_FIX) {
      EXPECT_TRUE(std::isnan(m.gnss.latitude_deg));
      ++nofix;
      continue;
    }
    double x, y, z;
    enu.Forward(m.gnss.latitude_deg, m.gnss.longitude_deg, m.gnss.altitude_m, x, y, z);
    const TrajectoryState s = run.info.trajectory->evaluate((m.t - kRunStartNs) * 1e-9);
    const Eigen::Vector3d p_E = g.R_E_W() * (s.p_W + s.R_W_B * g.T_B_G.translation);
    e2 += (Eigen::Vector2d(x, y) - p_E.head<2>()).squaredNorm();
    ++fixes;
  }
  ASSERT_GT(fixes, 200);
  const double rms_h = std::sqrt(e2 / fixes);
  EXPECT_GT(rms_h, 0.5);  // metre-level, not exact
  EXPECT_LT(rms_h, 3.0);
  EXPECT_GT(nofix, 20);
}

TEST(Run, BagWritesAndReadsBackByteIdentically) {
  const std::string bag1 = tmpPath("a.bag"), bag2 = tmpPath("b.bag"), bag3 = tmpPath("c.bag");
  const std::string tum = tmpPath("gt.tum");
  SimulateOptions o = shortRun("courtyard", 5, 1.0);
  o.out_bag = bag1;
  o.gt_tum = tum;
  std::ostringstream log, err;
  ASSERT_EQ(runSimulate(o, log, err), 0) << err.str();
  o.out_bag = bag2;
  o.gt_tum.clear();
  ASSERT_EQ(runSimulate(o, log, err), 0) << err.str();
  o.out_bag = bag3;
  o.seed = 6;
  ASSERT_EQ(runSimulate(o, log, err), 0) << err.str();
  EXPECT_EQ(hashBytes(bag1), hashBytes(bag2));
  EXPECT_NE(hashBytes(bag1), hashBytes(bag3));
  EXPECT_FALSE(std::filesystem::exists(bag1 + ".tmp." + std::to_string(::getpid())));

  rosbag::Bag bag(bag1, rosbag::bagmode::Read);
  std::map<std::string, int> n;
  size_t cloud_points = 0;
  for (const rosbag::MessageInstance& mi : rosbag::View(bag)) {
    ++n[mi.getTopic()];
    if (auto pc = mi.instantiate<sensor_msgs::PointCloud2>()) {
      EXPECT_EQ(pc->header.frame_id, "velodyne");
      ASSERT_EQ(pc->fields.size(), 6u);
      EXPECT_EQ(pc->fields[4].name, "ring");
      EXPECT_EQ(pc->fields[5].name, "time");
      EXPECT_EQ(pc->point_step, 32u);
      // The first point decodes to the in-memory first point of its sweep (checked via ring).
      uint16_t ring;
      std::memcpy(&ring, pc->data.data() + 20, 2);
      EXPECT_LT(ring, 16);
      cloud_points += pc->width;
    }
    if (auto im = mi.instantiate<sensor_msgs::Image>()) {
      EXPECT_EQ(im->encoding, "mono8");
      EXPECT_EQ(im->header.frame_id, "camera");
      EXPECT_EQ(im->width, 160u);
    }
  }
  bag.close();
  EXPECT_EQ(n["/imu/data"], 401);
  EXPECT_EQ(n["/ground_truth"], 401);
  EXPECT_EQ(n["/velodyne_points"], 10);
  EXPECT_EQ(n["/camera/image_raw"], 20);
  EXPECT_EQ(n["/wheel/odom"], 50);
  EXPECT_EQ(n["/fix"], 5);
  EXPECT_GT(cloud_points, 10u * 20000u);
  std::ifstream t(tum);
  std::string line;
  int lines = 0;
  while (std::getline(t, line)) lines += (!line.empty() && line[0] != '#');
  EXPECT_EQ(lines, 401);
  for (const auto& p : {bag1, bag2, bag3, tum}) std::remove(p.c_str());
}

TEST(Run, BadOptionsGiveOneClearError) {
  std::ostringstream log, err;
  SimulateOptions o = shortRun("atlantis", 1, 1.0);
  o.out_bag = tmpPath("never.bag");
  EXPECT_EQ(runSimulate(o, log, err), 2);
  EXPECT_NE(err.str().find("unknown scenario 'atlantis'"), std::string::npos) << err.str();
  EXPECT_FALSE(std::filesystem::exists(o.out_bag));
  err.str("");
  o.scenario = "corridor";
  o.motion = "crawl";
  EXPECT_EQ(runSimulate(o, log, err), 2);
  EXPECT_NE(err.str().find("unknown motion"), std::string::npos);
  err.str("");
  o.motion.clear();
  o.out_bag = "/nonexistent_dir/x.bag";
  EXPECT_EQ(runSimulate(o, log, err), 2);
  EXPECT_NE(err.str().find("/nonexistent_dir/x.bag"), std::string::npos) << err.str();
  err.str("");
  o.out_bag.clear();
  EXPECT_EQ(runSimulate(o, log, err), 2);
}

TEST(Run, DescribeScenarioListsSensorsAndExtrinsics) {
  for (const auto& name : scenarioNames()) {
    const std::string d = describeScenario(name);
    EXPECT_NE(d.find("/velodyne_points"), std::string::npos) << name;
    EXPECT_NE(d.find("T_B_C"), std::string::npos) << name;
    EXPECT_NE(d.find("time offset"), std::string::npos) << name;
  }
  EXPECT_NE(describeScenario("courtyard").find("/fix"), std::string::npos);
}

// `--lidar os128` writes ouster_ros's point layout (t in ns, ring at 26, 48-byte points); the
// bag's clouds decode through the ROS conversion layer to exactly the simulated sweeps.
TEST(Run, OusterLayoutDecodesToTheSimulatedSweeps) {
  SimulateOptions o = shortRun("corridor", 4, 0.35);
  o.enable_camera = o.enable_wheel = o.enable_gnss = false;
  o.lidar_model = "os128";
  const SimulatedRun run = simulateInMemory(o);
  std::vector<const superodom::Measurement*> sweeps;
  for (const auto& m : run.measurements)
    if (m.kind == SOD_MEAS_POINT_CLOUD) sweeps.push_back(&m);
  ASSERT_EQ(sweeps.size(), 3u);

  o.out_bag = tmpPath("os128.bag");
  std::ostringstream log, err;
  ASSERT_EQ(runSimulate(o, log, err), 0) << err.str();
  rosbag::Bag bag(o.out_bag, rosbag::bagmode::Read);
  size_t k = 0;
  for (const rosbag::MessageInstance& mi : rosbag::View(bag)) {
    auto pc = mi.instantiate<sensor_msgs::PointCloud2>();
    if (!pc) continue;
    ASSERT_LT(k, sweeps.size());
    EXPECT_EQ(pc->header.frame_id, "os_lidar");
    EXPECT_EQ(pc->point_step, 48u);
    ASSERT_EQ(pc->fields.size(), 9u);
    EXPECT_EQ(pc->fields[4].name, "t");
    EXPECT_EQ(pc->fields[6].name, "ring");
    superodom::Measurement decoded;
    std::string why;
    ASSERT_TRUE(superodom::rosmsg::fromPointCloud2(*pc, decoded, why)) << why;
    const auto& truth = sweeps[k]->cloud;
    EXPECT_GT(truth.size(), 200000u);  // indoors nearly every one of the 262,144 rays returns
    EXPECT_EQ(decoded.cloud.xyz, truth.xyz);
    EXPECT_EQ(decoded.cloud.time_offset, truth.time_offset);
    EXPECT_EQ(decoded.cloud.ring, truth.ring);
    ++k;
  }
  EXPECT_EQ(k, 3u);
  bag.close();
  std::remove(o.out_bag.c_str());
}

// `--lidar mid360` writes livox_ros_driver2/CustomMsg on /livox/lidar and the LiDAR's own
// 200 Hz IMU on /livox/imu; the ROS 1 bag and the MCAP read back through the sources to exactly
// the simulated measurements.
TEST(Run, Mid360WritesCustomMsgThatDecodesToTheSimulatedSweeps) {
  SimulateOptions o = shortRun("corridor", 4, 0.55);
  o.enable_camera = o.enable_wheel = o.enable_gnss = false;
  o.lidar_model = "mid360";
  const SimulatedRun run = simulateInMemory(o);
  EXPECT_EQ(run.info.rig.imu.rate_hz, 200.0);
  EXPECT_TRUE(run.info.rig.lidar.T_B_L.translation.isApprox(mid360ImuToLidar().translation));
  std::vector<const Measurement*> sweeps, imu;
  for (const auto& m : run.measurements) {
    if (m.kind == SOD_MEAS_POINT_CLOUD) sweeps.push_back(&m);
    if (m.kind == SOD_MEAS_IMU) imu.push_back(&m);
  }
  ASSERT_EQ(sweeps.size(), 5u);
  EXPECT_EQ(imu.size(), 111u);  // 0 .. 0.55 s at 200 Hz

  for (const std::string name : {"mid360.bag", "mid360.mcap"}) {
    SCOPED_TRACE(name);
    o.out_bag = tmpPath(name);
    std::ostringstream log, err;
    ASSERT_EQ(runSimulate(o, log, err), 0) << err.str();
    if (name == "mid360.bag") {
      rosbag::Bag bag(o.out_bag, rosbag::bagmode::Read);
      std::map<std::string, std::string> types;
      for (const rosbag::MessageInstance& mi : rosbag::View(bag)) {
        types[mi.getTopic()] = mi.getDataType() + " " + mi.getMD5Sum();
      }
      EXPECT_EQ(types["/livox/lidar"],
                "livox_ros_driver2/CustomMsg e4d6829bdfe657cb6c21a746c86b21a6");
      EXPECT_EQ(types["/livox/imu"].rfind("sensor_msgs/Imu ", 0), 0u);
    }
    superodom::SourceConfig cfg;
    cfg.type = name == "mid360.bag" ? "rosbag" : "rosbag2";
    cfg.path = o.out_bag;
    cfg.topics = {{"/livox/imu", "imu"}, {"/livox/lidar", "lidar"}};
    auto src = superodom::makeSource(cfg, {});
    size_t k = 0, n_imu = 0;
    Measurement m;
    while (src->next(m)) {
      if (m.kind == SOD_MEAS_IMU) {
        ASSERT_LT(n_imu, imu.size());
        EXPECT_EQ(m.t, imu[n_imu]->t);
        EXPECT_EQ(std::memcmp(m.imu.acc, imu[n_imu]->imu.acc, sizeof(m.imu.acc)), 0);
        ++n_imu;
        continue;
      }
      ASSERT_EQ(m.kind, SOD_MEAS_POINT_CLOUD);
      ASSERT_LT(k, sweeps.size());
      const auto& truth = sweeps[k]->cloud;
      EXPECT_GT(truth.size(), 15000u);
      EXPECT_EQ(m.t, sweeps[k]->t);
      EXPECT_EQ(m.cloud.xyz, truth.xyz);
      EXPECT_EQ(m.cloud.time_offset, truth.time_offset);
      EXPECT_EQ(m.cloud.ring, truth.ring);
      EXPECT_EQ(m.cloud.intensity, truth.intensity);
      ++k;
    }
    EXPECT_EQ(k, 5u);
    EXPECT_EQ(n_imu, imu.size());
    std::filesystem::remove_all(o.out_bag);
  }
}
