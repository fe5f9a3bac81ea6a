// Sensor models of the simulator. Every model reads the ground-truth Trajectory and (for the
// exteroceptive ones) the World, draws its noise from its own seeded Rng stream, and produces
// superodom::Measurement values stamped on the sensor's clock: stamp = t_true - time_offset_s
// (so a deployment with the same time_offset_s recovers t_true = stamp + offset).
// Parameter defaults are documented in core/sim/README.md.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "core/config/deployment.h"
#include "core/io/measurement.h"
#include "core/sim/random.h"
#include "core/sim/trajectory.h"
#include "core/sim/world.h"

namespace superodom::sim {

// Run time zero: measurement stamps are t0 + t [ns]. 2020-09-13T12:26:40Z, a plausible ROS time.
constexpr int64_t kRunStartNs = 1600000000000000000LL;
inline int64_t toNs(double t_s) {
  return kRunStartNs + static_cast<int64_t>(std::llround(t_s * 1e9));
}

// Makes T_B_S from a translation [m] and roll/pitch/yaw [deg] (R = Rz Ry Rx) on top of a base
// axis permutation R_base (e.g. camera z forward).
Extrinsic makeExtrinsic(const Eigen::Vector3d& t_B_S, double roll_deg, double pitch_deg,
                        double yaw_deg,
                        const Eigen::Matrix3d& R_base = Eigen::Matrix3d::Identity());

// Xsens MTi-100-class IMU (datasheet: gyro noise 0.01 deg/s/sqrt(Hz), accelerometer
// 60 ug/sqrt(Hz)); random walks chosen to match its ~10 deg/h and ~15 ug in-run bias stability.
struct ImuParams {
  double rate_hz = 400.0;
  double gyro_noise_density = 1.75e-4;  // [rad/s/sqrt(Hz)]
  double acc_noise_density = 5.9e-4;    // [m/s^2/sqrt(Hz)]
  double gyro_random_walk = 2.0e-5;     // [rad/s^2/sqrt(Hz)]
  double acc_random_walk = 1.0e-4;      // [m/s^3/sqrt(Hz)]
  double gyro_bias_sigma = 2.0e-3;      // initial bias draw, per axis [rad/s]
  double acc_bias_sigma = 0.03;         // initial bias draw, per axis [m/s^2]
  double gravity = 9.81;                // W has g_W = (0, 0, -gravity)
  static ImuParams noiseFree();
};

struct ImuTruth {
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero(), b_g = Eigen::Vector3d::Zero();
};

// IMU from the analytic trajectory derivatives:
//   omega_m = omega_B + b_g + n_g,   a_m = R_W_B^T (a_W - g_W) + b_a + n_a,
// with discrete white noise sigma_d = density * sqrt(rate) and biases b_{k+1} = b_k +
// random_walk * sqrt(dt) * N(0, 1) (Forster et al. 2015, Sec. IV; Kalibr IMU noise model).
class ImuModel {
 public:
  ImuModel(const ImuParams& p, uint64_t seed);
  // Sample k at t = k / rate. Must be called with k = 0, 1, 2, ... (the biases walk).
  Measurement sample(const Trajectory& traj, int64_t k, ImuTruth* truth = nullptr);
  const ImuParams& params() const { return p_; }

 private:
  ImuParams p_;
  Rng rng_;
  Eigen::Vector3d b_a_, b_g_;
};

// A spinning LiDAR. The defaults are a Velodyne VLP-16: 16 lasers at -15..+15 deg in 2 deg
// steps, spinning at 10 Hz with 0.2 deg azimuth resolution (1800 firing columns of 55.56 us;
// lasers fire 2.304 us apart inside a column), 100 m range, +-3 cm accuracy (here Gaussian
// sigma 2 cm). lidarModel() gives the other models (`superodom simulate --lidar`).
struct LidarParams {
  std::string model = "vlp16";
  std::string frame_id = "velodyne";
  double rate_hz = 10.0;
  int columns = 1800;  // 360 / 0.2 deg
  double min_elevation_deg = -15.0, max_elevation_deg = 15.0;
  int rings = 16;
  // Laser elevations [deg], ascending (ring 0 = lowest); empty: `rings` evenly spaced between
  // min_elevation_deg and max_elevation_deg.
  std::vector<double> elevations_deg;
  double laser_firing_dt_s = 2.304e-6;
  // Lasers that fire at the same instant (a firing group); groups follow each other by
  // laser_firing_dt_s inside a column.
  int lasers_per_firing = 1;
  double range_noise_sigma = 0.02;  // [m]
  double min_range = 0.4, max_range = 100.0;
  double dropout_probability = 0.003;  // random missing returns
  double grazing_cos_min = 0.03;       // no return below this |cos(incidence)|
  // Airborne obscurants (dust scenario): spurious near returns in [dust_min, dust_max] [m].
  double dust_return_probability = 0.0;
  double dust_min_range = 0.5, dust_max_range = 2.0;
  // Cloud message in the bag: "velodyne" (PointCloud2, velodyne_pointcloud's x y z intensity
  // ring time, time float32 [s]), "ouster" (PointCloud2, ouster_ros's x y z intensity t
  // reflectivity ring ambient range, t uint32 [ns]) or "livox" (livox_ros_driver2/CustomMsg:
  // offset_time [ns], line, reflectivity).
  std::string cloud_layout = "velodyne";
  // "spinning": `columns` firing columns per revolution of `rings` lasers (above). "livox": a
  // non-repetitive pattern of `rings` lasers firing in turn at point_rate_hz (ring = i mod
  // rings); each sweeps azimuth at spin_hz and nods between min_elevation_deg and
  // max_elevation_deg as a triangle wave at nod_hz (laser r r/rings of a turn and r/(4 rings) of
  // a nod after laser 0). The rates are incommensurate with rate_hz and with each other, so the
  // traces move from one sweep to the next: at 0.5 deg resolution a MID-360 frame covers ~22 %
  // of the field of view, ten frames ~94 % (and any 2 deg cell is hit in ~90 % of frames).
  std::string scan_pattern = "spinning";
  double point_rate_hz = 200000.0, spin_hz = 10.37, nod_hz = 463.71;
  Extrinsic T_B_L;
  double time_offset_s = 0.0;
};

// The LiDAR models the simulator knows: "vlp16" (Velodyne VLP-16, the default), "hdl64"
// (Velodyne HDL-64E S2-like: 64 lasers from +2 to -24.9 deg, upper block of 32 at ~1/3 deg
// and lower block at ~1/2 deg spacing, 2083 columns at 10 Hz (0.173 deg), an upper and a lower
// laser firing together every 1.44 us, 120 m, sigma 2 cm: ~130k returns per sweep indoors),
// "os128" (Ouster OS1-128-like: 128 beams evenly over 45 deg, 2048 columns at 10 Hz, all beams
// of a column at once, 0.5-120 m, sigma 2.5 cm, ouster_ros layout: ~260k returns indoors),
// "mid360" (Livox MID-360-like: 360 x 59 deg (-7 to +52 deg) non-repetitive pattern of 4
// lasers, 200k points/s in 10 Hz frames of 20000, 0.1-40 m, sigma 2 cm, written as
// livox_ros_driver2/CustomMsg; with its own IMU, mid360Imu()).
// Returns `base` with the model's optics, scan pattern and layout; the mounting (T_B_L, time
// offset) and the scenario's obscurants are kept. Throws std::invalid_argument on an unknown
// name, listing the known ones.
LidarParams lidarModel(const std::string& name, const LidarParams& base);
const std::vector<std::string>& lidarModelNames();

// The MID-360's built-in IMU (a TDK ICM-40609-D, 200 Hz; datasheet noise 4.5 mdeg/s/sqrt(Hz)
// and 100 ug/sqrt(Hz); random walks and initial biases of a consumer MEMS part) and its place:
// B = that IMU, the LiDAR at t_B_L = (-0.011, -0.02329, 0.04412) m, axes aligned (the MID-360
// user manual gives the IMU at (11.0, 23.29, -44.12) mm in the point cloud frame).
ImuParams mid360Imu(double gravity);
Extrinsic mid360ImuToLidar();

// One sweep: rays cast from the pose at each firing time (motion distortion), points expressed
// in L at their own firing time, per-point time offset (ns since the sweep stamp) and ring
// (0 = lowest laser). The sweep stamp is its first firing; the message is available at its end.
class LidarModel {
 public:
  LidarModel(const LidarParams& p, uint64_t seed);
  Measurement sweep(const Trajectory& traj, const World& world, double t_start);
  const LidarParams& params() const { return p_; }
  double elevationRad(int ring) const;

 private:
  // The return of the ray d_L (unit, in L) from L at origin o_W with rotation R_W_L, if any:
  // range noise, intensity, obscurants, dropouts and the range limits; appended to `cloud`.
  void castPoint(const World& world, const Eigen::Vector3d& o_W, const Eigen::Matrix3d& R_W_L,
                 const Eigen::Vector3d& d_L, int ring, int64_t time_offset_ns,
                 PointCloudData& cloud);
  Measurement sweepNonRepetitive(const Trajectory& traj, const World& world, double t_start);
  LidarParams p_;
  Rng rng_;
  std::vector<int> firing_order_;  // ring of the i-th laser fired in a column
};

struct LightZone {
  Aabb region;
  double level = 1.0;
};

// Illumination and participating media that the camera sees.
struct Environment {
  double ambient_light = 1.0;    // irradiance scale outside every zone (1 = well lit)
  std::vector<LightZone> zones;  // first containing zone wins
  Eigen::Vector3d key_light_dir = Eigen::Vector3d(0.3, 0.5, 0.81).normalized();
  double headlamp = 0.0;         // carried light along the view ray (UAV in a cave)
  double headlamp_range = 6.0;   // [m] half-power distance
  double sky_radiance = 0.0;     // radiance of rays that hit nothing (outdoors)
  double haze_extinction = 0.0;  // [1/m] (dust)
  double haze_airlight = 0.0;    // radiance of the haze itself
  double lightAt(const Eigen::Vector3d& p_W) const;
};

struct CameraParams {
  enum class Model { kPinhole, kFisheyeEquidistant };
  std::string frame_id = "camera";
  Model model = Model::kPinhole;
  int width = 640, height = 512;
  double fx = 330.0, fy = 330.0, cx = 319.5, cy = 255.5;  // [px]; fisheye uses r = f * theta
  double rate_hz = 20.0;
  double exposure_gain = 1.0;        // DN = 255 * gain * radiance (fixed exposure)
  double dn_per_electron = 0.03;     // at gain 1 (full well ~8500 e-): shot noise
  double read_noise_dn = 1.0;        // at gain 1, multiplied by the gain
  double max_view_angle_deg = 89.0;  // fisheye: pixels beyond this angle are black (image circle)
  Extrinsic T_B_C;
  double time_offset_s = 0.0;
  int render_threads = 2;  // rays in parallel; noise is drawn serially (deterministic)
};

// Global-shutter grayscale camera: one ray per pixel through the pixel centre.
class CameraModel {
 public:
  CameraModel(const CameraParams& p, uint64_t seed);
  // Unit ray in C (z forward, x right, y down) of pixel (u, v); false outside the image circle.
  bool pixelRay(double u, double v, Eigen::Vector3d& ray_C) const;
  // Radiance image (no noise), row-major, width*height.
  void renderRadiance(const World& world, const Environment& env, const Eigen::Matrix3d& R_W_C,
                      const Eigen::Vector3d& p_W_C, std::vector<float>& radiance) const;
  Measurement frame(const Trajectory& traj, const World& world, const Environment& env,
                    double t_true);
  const CameraParams& params() const { return p_; }

 private:
  CameraParams p_;
  Rng rng_;
  std::vector<Eigen::Vector3f> rays_C_;  // per pixel; zero = outside the image circle
};

// Differential-drive wheel odometry as a body twist of frame O (x forward, z up):
// forward speed and yaw rate only (non-holonomic), with a per-run scale error and injected slip
// stretches where the wheels spin (measured speed too high). The stretches are drawn from the
// seed, or given explicitly (`slip_override`) for slip tests; the IMU and the ground truth always
// follow the true motion.
struct WheelParams {
  double rate_hz = 50.0;
  double speed_noise_sigma = 0.02;     // [m/s]
  double yaw_rate_noise_sigma = 0.01;  // [rad/s]
  double scale_error_sigma = 0.02;     // per-run speed scale error (drawn from the seed)
  double yaw_scale_error_sigma = 0.01;
  double slip_events_per_minute = 3.0;
  double slip_min_s = 1.0, slip_max_s = 3.0;
  double slip_min_gain = 0.3, slip_max_gain = 0.8;  // measured = true * (1 + gain)
  Extrinsic T_B_O;
  double time_offset_s = 0.0;
};

// [t0, t1) in trajectory time [s]. Wheel slip: measured forward speed = true * (1 + gain), plus
// `yaw_rate` [rad/s] added to the measured yaw rate (a skid). GNSS outages use t0, t1 only.
struct SlipInterval {
  double t0, t1, gain;
  double yaw_rate = 0.0;
};

class WheelModel {
 public:
  // `slip_override`, when given, replaces the drawn slip stretches. They are still drawn, so every
  // noise stream (and so the rest of the output) is the same as without the override.
  WheelModel(const WheelParams& p, uint64_t seed, double duration_s,
             const std::vector<SlipInterval>* slip_override = nullptr);
  Measurement sample(const Trajectory& traj, double t_true);
  const std::vector<SlipInterval>& slips() const { return slips_; }
  double scaleError() const { return scale_; }

 private:
  WheelParams p_;
  Rng rng_;
  double scale_ = 0.0, yaw_scale_ = 0.0;
  std::vector<SlipInterval> slips_;
};

// GNSS receiver (NavSatFix) of the antenna at T_B_G: ENU position error = first-order
// Gauss-Markov bias (multipath/atmosphere) + white noise; outages report NO_FIX (NaN position).
// W relates to the local ENU frame E of the origin by a yaw: p_E = Rz(enu_yaw) p_W.
struct GnssParams {
  double rate_hz = 5.0;
  double latitude_deg = 40.4433, longitude_deg = -79.9436, altitude_m = 280.0;  // origin of E
  double enu_yaw_deg = 25.0;
  double horizontal_sigma = 0.8, vertical_sigma = 1.5;  // white [m]
  double bias_sigma = 0.5, bias_tau_s = 60.0;           // Gauss-Markov per axis
  double outages_per_minute = 1.5;
  double outage_min_s = 3.0, outage_max_s = 8.0;
  Extrinsic T_B_G;
  double time_offset_s = 0.0;
  Eigen::Matrix3d R_E_W() const;
};

class GnssModel {
 public:
  GnssModel(const GnssParams& p, uint64_t seed, double duration_s);
  Measurement sample(const Trajectory& traj, double t_true);
  const std::vector<SlipInterval>& outages() const { return outages_; }

 private:
  GnssParams p_;
  Rng rng_;
  Eigen::Vector3d bias_ = Eigen::Vector3d::Zero();
  double last_t_ = -1.0;
  std::vector<SlipInterval> outages_;
};

}  // namespace superodom::sim
