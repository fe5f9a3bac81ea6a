// Embeds a superodom deployment in a program with its own input loop: the Husky drive's IMU and
// wheel odometry, read from CSV files as a driver would hand them over, pushed into the
// pipeline; IMU-rate odometry and keyframes come back through callbacks.
//
//   husky_csv_odometry DEPLOYMENT.json IMU.csv WHEEL.csv OUT_DIR [--every N]
//
// IMU.csv:   t[s],t_bag[s],qx,qy,qz,qw,wx,wy,wz[rad/s],ax,ay,az[m/s^2]   (# lines skipped)
// WHEEL.csv: t[s],t_bag[s],x,y,z,qx,qy,qz,qw,vx,vy,vz[m/s],wx,wy,wz[rad/s]
// (the layout of ../shared/data/robot_localization_husky_test1/{imu,wheel_odom}.csv). The
// wheel twist's covariance is not in the CSV: it is the controller's published one (0.001 on
// the linear and roll/pitch rates, 0.03 on the yaw rate, the same as in the bag).
#include <superodom/runtime.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct Row {
  sod_time_ns t = 0;
  std::vector<double> v;  // the columns after the two time columns
};

// Seconds with up to nine decimals to integer nanoseconds, exactly (no double rounding).
sod_time_ns parseSeconds(const std::string& s) {
  const size_t dot = s.find('.');
  const long long whole = std::stoll(s.substr(0, dot));
  long long frac = 0;
  if (dot != std::string::npos) {
    std::string f = s.substr(dot + 1, 9);
    f.resize(9, '0');
    frac = std::stoll(f);
  }
  return static_cast<sod_time_ns>(whole * 1000000000LL + frac);
}

std::vector<Row> readCsv(const std::string& path, size_t columns) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::vector<Row> rows;
  std::string line;
  size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    std::string cell;
    std::vector<std::string> cells;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (cells.size() != columns)
      throw std::runtime_error(path + ":" + std::to_string(line_no) + ": expected " +
                               std::to_string(columns) + " columns, found " +
                               std::to_string(cells.size()));
    Row r;
    r.t = parseSeconds(cells[0]);
    for (size_t i = 2; i < cells.size(); ++i) r.v.push_back(std::stod(cells[i]));
    rows.push_back(std::move(r));
  }
  return rows;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::cerr << "usage: husky_csv_odometry DEPLOYMENT.json IMU.csv WHEEL.csv OUT_DIR [--every N]\n";
    return 2;
  }
  int every = 300;  // print one IMU-rate state in `every`
  if (argc >= 7 && std::string(argv[5]) == "--every") every = std::max(1, std::atoi(argv[6]));
  try {
    const std::vector<Row> imu = readCsv(argv[2], 12);
    const std::vector<Row> wheel = readCsv(argv[3], 15);

    superodom::runtime::Options options;
    options.write_outputs = true;
    options.output_directory = argv[4];
    auto pipeline = superodom::runtime::Pipeline::fromFile(argv[1], options);

    uint64_t states = 0;
    pipeline->onImuState([&](const superodom::runtime::ImuState& s) {
      if (states++ % every != 0) return;
      // Standard deviation of the horizontal position, from the covariance's dp_W block.
      const double sd_xy = std::sqrt(s.covariance[0] + s.covariance[16]);
      std::printf("odometry t=%.3f p_W=(%.2f, %.2f, %.2f) m  v_W=(%.2f, %.2f, %.2f) m/s  "
                  "sd_xy=%.2f m\n",
                  static_cast<double>(s.t) * 1e-9, s.p_W[0], s.p_W[1], s.p_W[2], s.v_W[0],
                  s.v_W[1], s.v_W[2], sd_xy);
    });
    uint64_t keyframes = 0;
    pipeline->onKeyframe([&](const superodom::runtime::Keyframe&) { ++keyframes; });
    pipeline->onHealth([](const superodom::runtime::HealthEvent& e) {
      std::printf("health t=%.3f %s %s: %s\n", static_cast<double>(e.t) * 1e-9,
                  e.module.c_str(), e.state.c_str(), e.reason.c_str());
    });
    pipeline->start();

    // The program's own input loop: both streams merged in time order, as a driver thread
    // would deliver them.
    size_t i = 0, j = 0;
    while (i < imu.size() || j < wheel.size()) {
      if (j >= wheel.size() || (i < imu.size() && imu[i].t <= wheel[j].t)) {
        const std::vector<double>& v = imu[i].v;  // q(4), w(3), a(3)
        const double gyro[3] = {v[4], v[5], v[6]};
        const double acc[3] = {v[7], v[8], v[9]};
        pipeline->pushImu(pipeline->imuSensor(), imu[i].t, gyro, acc);
        ++i;
      } else {
        const std::vector<double>& v = wheel[j].v;  // p(3), q(4), v(3), w(3)
        sod_wheel_odometry w{};
        w.struct_size = sizeof(w);
        w.t = wheel[j].t;
        w.kind = SOD_WHEEL_BODY_TWIST;
        for (int k = 0; k < 3; ++k) {
          w.linear[k] = v[7 + k];
          w.angular[k] = v[10 + k];
        }
        const double var[6] = {0.001, 0.001, 0.001, 0.001, 0.001, 0.03};
        for (int k = 0; k < 6; ++k) w.covariance[7 * k] = var[k];
        pipeline->pushWheel("wheel", w);
        ++j;
      }
    }
    pipeline->writeOutputs();  // finishes the pipeline first
    std::printf("%llu IMU samples, %llu IMU-rate states, %llu keyframes; outputs in %s\n",
                static_cast<unsigned long long>(pipeline->imuSamples()),
                static_cast<unsigned long long>(states),
                static_cast<unsigned long long>(keyframes), argv[4]);
    for (const auto& c : pipeline->factorCounts())
      std::printf("factors %s: %llu submitted, %llu accepted, %llu rejected\n", c.plugin.c_str(),
                  static_cast<unsigned long long>(c.submitted),
                  static_cast<unsigned long long>(c.accepted),
                  static_cast<unsigned long long>(c.rejected));
    return pipeline->initialized() ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "husky_csv_odometry: " << e.what() << "\n";
    return 1;
  }
}
