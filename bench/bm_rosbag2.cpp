// Reading one recording as a ROS 1 bag (uncompressed as `superodom simulate` writes it, and
// recompressed with LZ4 and bz2 as `rosbag compress` would) and as ROS 2 bags (MCAP with
// uncompressed, LZ4 or zstd chunks; sqlite3), side by side, through the source the pipeline
// uses: every message decoded and converted to a Measurement. The recording: `superodom
// simulate --scenario corridor --duration 10 --no-gnss` (400 Hz IMU, 10 Hz VLP-16, 20 Hz
// 640x512 camera, 50 Hz wheel odometry), written once per process into a temporary directory.
#include <benchmark/benchmark.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <unistd.h>

#include <filesystem>
#include <map>
#include <sstream>

#include "core/io/source.h"
#include "core/sim/simulator.h"

namespace {

using namespace superodom;
namespace fs = std::filesystem;

struct Recording {
  fs::path dir;
  std::map<std::string, std::string> path;  // form -> bag
  Recording() {
    dir = fs::temp_directory_path() /
          ("superodom_bm_rosbag2_" + std::to_string(static_cast<long>(::getpid())));
    fs::create_directories(dir);
    const std::pair<const char*, const char*> forms[] = {{"ros1", "sim.bag"},
                                                         {"mcap_zstd", "zstd.mcap"},
                                                         {"mcap_lz4", "lz4.mcap"},
                                                         {"mcap_none", "none.mcap"},
                                                         {"db3", "sim.db3"}};
    for (const auto& [form, name] : forms) {
      sim::SimulateOptions o;
      o.scenario = "corridor";
      o.seed = 1;
      o.duration_s = 10;
      o.enable_gnss = false;
      o.out_bag = (dir / name).string();
      const std::string f = form;
      if (f.rfind("mcap_", 0) == 0) o.compression = f.substr(5);
      std::ostringstream log, err;
      if (sim::runSimulate(o, log, err) != 0) throw std::runtime_error(err.str());
      path[form] = o.out_bag;
    }
    // The ROS 1 bag recompressed, message for message.
    for (const auto& [form, c] : {std::pair<std::string, rosbag::compression::CompressionType>{
                                      "ros1_lz4", rosbag::compression::LZ4},
                                  {"ros1_bz2", rosbag::compression::BZ2}}) {
      rosbag::Bag in(path.at("ros1"), rosbag::bagmode::Read);
      rosbag::Bag out((dir / (form + ".bag")).string(), rosbag::bagmode::Write);
      out.setCompression(c);
      for (const rosbag::MessageInstance& m : rosbag::View(in)) {
        out.write(m.getTopic(), m.getTime(), m, m.getConnectionHeader());
      }
      out.close();
      path[form] = (dir / (form + ".bag")).string();
    }
  }
  ~Recording() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

const Recording& recording() {
  static const Recording r;
  return r;
}

void readBag(benchmark::State& state, const std::string& form) {
  SourceConfig cfg;
  cfg.type = form.rfind("ros1", 0) == 0 ? "rosbag" : "rosbag2";
  cfg.path = recording().path.at(form);
  cfg.topics = {{"/imu/data", "imu"},
                {"/velodyne_points", "lidar"},
                {"/camera/image_raw", "camera"},
                {"/wheel/odom", "wheel"}};
  int64_t n = 0;
  for (auto _ : state) {
    auto src = makeSource(cfg, {});
    Measurement m;
    while (src->next(m)) ++n;
  }
  state.SetItemsProcessed(n);
  state.counters["file_MB"] = static_cast<double>(fs::file_size(cfg.path)) / 1e6;
}
// Time: wall clock; CPU: the whole process's (the MCAP reader decompresses the next chunk on a
// second thread while the current one is converted).

void BM_ReadBag_Ros1(benchmark::State& s) { readBag(s, "ros1"); }
void BM_ReadBag_Ros1Lz4(benchmark::State& s) { readBag(s, "ros1_lz4"); }
void BM_ReadBag_Ros1Bz2(benchmark::State& s) { readBag(s, "ros1_bz2"); }
void BM_ReadBag_Ros2McapZstd(benchmark::State& s) { readBag(s, "mcap_zstd"); }
void BM_ReadBag_Ros2McapLz4(benchmark::State& s) { readBag(s, "mcap_lz4"); }
void BM_ReadBag_Ros2McapNone(benchmark::State& s) { readBag(s, "mcap_none"); }
void BM_ReadBag_Ros2Db3(benchmark::State& s) { readBag(s, "db3"); }
BENCHMARK(BM_ReadBag_Ros1)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
BENCHMARK(BM_ReadBag_Ros1Lz4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();
BENCHMARK(BM_ReadBag_Ros1Bz2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();
BENCHMARK(BM_ReadBag_Ros2McapZstd)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();
BENCHMARK(BM_ReadBag_Ros2McapLz4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();
BENCHMARK(BM_ReadBag_Ros2McapNone)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();
BENCHMARK(BM_ReadBag_Ros2Db3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();

}  // namespace
