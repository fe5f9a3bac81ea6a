#include "core/sim/sensors.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>

namespace superodom::sim {
namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;

Eigen::Matrix3d rpy(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

// Intervals (outages, slips) as a Poisson process over [2 s, duration]: the first seconds stay
// clean so estimators can initialise.
std::vector<SlipInterval> drawIntervals(Rng& rng, double per_minute, double min_s, double max_s,
                                        double gain_lo, double gain_hi, double duration) {
  std::vector<SlipInterval> out;
  if (per_minute <= 0.0) return out;
  double t = 2.0;
  while (true) {
    t += -std::log(std::max(1e-12, 1.0 - rng.uniform())) * 60.0 / per_minute;
    if (t >= duration) break;
    const double len = rng.uniform(min_s, max_s);
    out.push_back({t, t + len, rng.uniform(gain_lo, gain_hi)});
    t += len;
  }
  return out;
}

const SlipInterval* findInterval(const std::vector<SlipInterval>& v, double t) {
  for (const auto& s : v) {
    if (t >= s.t0 && t < s.t1) return &s;
  }
  return nullptr;
}

}  // namespace

Extrinsic makeExtrinsic(const Eigen::Vector3d& t_B_S, double roll_deg, double pitch_deg,
                        double yaw_deg, const Eigen::Matrix3d& R_base) {
  Extrinsic e;
  e.translation = t_B_S;
  e.rotation = Eigen::Quaterniond(rpy(roll_deg * kDeg, pitch_deg * kDeg, yaw_deg * kDeg) * R_base);
  e.rotation.normalize();
  return e;
}

ImuParams ImuParams::noiseFree() {
  ImuParams p;
  p.gyro_noise_density = p.acc_noise_density = 0.0;
  p.gyro_random_walk = p.acc_random_walk = 0.0;
  p.gyro_bias_sigma = p.acc_bias_sigma = 0.0;
  return p;
}

ImuModel::ImuModel(const ImuParams& p, uint64_t seed) : p_(p), rng_(seed, "imu") {
  if (!(p.rate_hz > 0.0)) throw std::invalid_argument("ImuModel: rate_hz must be > 0");
  for (int a = 0; a < 3; ++a) b_g_[a] = rng_.normal(p.gyro_bias_sigma);
  for (int a = 0; a < 3; ++a) b_a_[a] = rng_.normal(p.acc_bias_sigma);
}

Measurement ImuModel::sample(const Trajectory& traj, int64_t k, ImuTruth* truth) {
  const double dt = 1.0 / p_.rate_hz;
  const double t = static_cast<double>(k) * dt;
  if (k > 0) {  // bias random walk over one sample interval
    const double sg = p_.gyro_random_walk * std::sqrt(dt), sa = p_.acc_random_walk * std::sqrt(dt);
    for (int a = 0; a < 3; ++a) b_g_[a] += rng_.normal(sg);
    for (int a = 0; a < 3; ++a) b_a_[a] += rng_.normal(sa);
  }
  const TrajectoryState s = traj.evaluate(t);
  const Eigen::Vector3d g_W(0, 0, -p_.gravity);
  const Eigen::Vector3d f_B = s.R_W_B.transpose() * (s.a_W - g_W);
  const double ng = p_.gyro_noise_density * std::sqrt(p_.rate_hz);
  const double na = p_.acc_noise_density * std::sqrt(p_.rate_hz);
  Measurement m;
  m.kind = SOD_MEAS_IMU;
  m.sensor = "imu";
  m.t = toNs(t);
  for (int a = 0; a < 3; ++a) m.imu.gyro[a] = s.omega_B[a] + b_g_[a] + rng_.normal(ng);
  for (int a = 0; a < 3; ++a) m.imu.acc[a] = f_B[a] + b_a_[a] + rng_.normal(na);
  if (truth) {
    truth->b_a = b_a_;
    truth->b_g = b_g_;
  }
  return m;
}

const std::vector<std::string>& lidarModelNames() {
  static const std::vector<std::string> names = {"vlp16", "hdl64", "os128", "mid360"};
  return names;
}

LidarParams lidarModel(const std::string& name, const LidarParams& base) {
  LidarParams p = base;
  const LidarParams vlp16;
  auto optics = [&](const LidarParams& m) {
    p.model = m.model;
    p.frame_id = m.frame_id;
    p.rate_hz = m.rate_hz;
    p.columns = m.columns;
    p.min_elevation_deg = m.min_elevation_deg;
    p.max_elevation_deg = m.max_elevation_deg;
    p.rings = m.rings;
    p.elevations_deg = m.elevations_deg;
    p.laser_firing_dt_s = m.laser_firing_dt_s;
    p.lasers_per_firing = m.lasers_per_firing;
    p.range_noise_sigma = m.range_noise_sigma;
    p.min_range = m.min_range;
    p.max_range = m.max_range;
    p.cloud_layout = m.cloud_layout;
    p.scan_pattern = m.scan_pattern;
    p.point_rate_hz = m.point_rate_hz;
    p.spin_hz = m.spin_hz;
    p.nod_hz = m.nod_hz;
  };
  if (name == "vlp16") {
    optics(vlp16);
  } else if (name == "hdl64") {
    LidarParams m;
    m.model = "hdl64";
    m.frame_id = "velodyne";
    m.rings = 64;
    // Lower block: 32 lasers from -24.9 to -8.83 deg (~0.52 deg apart); upper block: 32 from
    // -8.33 to +2.0 deg (~0.33 deg apart), as the HDL-64E S2's two laser blocks.
    for (int i = 0; i < 32; ++i) m.elevations_deg.push_back(-24.9 + (24.9 - 8.83) * i / 31.0);
    for (int i = 0; i < 32; ++i) m.elevations_deg.push_back(-8.33 + (8.33 + 2.0) * i / 31.0);
    m.min_elevation_deg = -24.9;
    m.max_elevation_deg = 2.0;
    m.columns = 2083;  // 0.1728 deg at 10 Hz
    m.laser_firing_dt_s = 1.44e-6;
    m.lasers_per_firing = 2;  // one upper and one lower laser at a time
    m.range_noise_sigma = 0.02;
    m.min_range = 0.9;
    m.max_range = 120.0;
    optics(m);
  } else if (name == "os128") {
    LidarParams m;
    m.model = "os128";
    m.frame_id = "os_lidar";
    m.rings = 128;
    m.min_elevation_deg = -22.5;
    m.max_elevation_deg = 22.5;
    m.columns = 2048;
    m.laser_firing_dt_s = 0.0;
    m.lasers_per_firing = 128;  // a column's beams fire at once
    m.range_noise_sigma = 0.025;
    m.min_range = 0.5;
    m.max_range = 120.0;
    m.cloud_layout = "ouster";
    optics(m);
  } else if (name == "mid360") {
    LidarParams m;
    m.model = "mid360";
    m.frame_id = "livox_frame";  // livox_ros_driver2's default frame
    m.rings = 4;
    m.min_elevation_deg = -7.0;
    m.max_elevation_deg = 52.0;
    m.scan_pattern = "livox";
    m.point_rate_hz = 200000.0;  // 20000 points per 10 Hz frame
    m.columns = 1;               // unused by the pattern
    m.laser_firing_dt_s = 1.0 / m.point_rate_hz;
    m.range_noise_sigma = 0.02;
    m.min_range = 0.1;
    m.max_range = 40.0;  // at 10 % reflectivity
    m.cloud_layout = "livox";
    optics(m);
  } else {
    std::string known;
    for (const auto& n : lidarModelNames()) known += (known.empty() ? "" : ", ") + n;
    throw std::invalid_argument("unknown LiDAR model '" + name + "' (valid: " + known + ")");
  }
  return p;
}

ImuParams mid360Imu(double gravity) {
  ImuParams p;
  p.rate_hz = 200.0;
  p.gyro_noise_density = 4.5e-3 * kDeg;    // 4.5 mdeg/s/sqrt(Hz) [rad/s/sqrt(Hz)]
  p.acc_noise_density = 100e-6 * 9.80665;  // 100 ug/sqrt(Hz) [m/s^2/sqrt(Hz)]
  p.gyro_random_walk = 5.0e-5;             // [rad/s^2/sqrt(Hz)]
  p.acc_random_walk = 3.0e-4;              // [m/s^3/sqrt(Hz)]
  p.gyro_bias_sigma = 5.0e-3;              // ~0.3 deg/s
  p.acc_bias_sigma = 0.05;
  p.gravity = gravity;
  return p;
}

Extrinsic mid360ImuToLidar() {
  Extrinsic e;
  e.translation = Eigen::Vector3d(-0.011, -0.02329, 0.04412);
  return e;
}

LidarModel::LidarModel(const LidarParams& p, uint64_t seed) : p_(p), rng_(seed, "lidar") {
  if (p.rings < 1 || p.columns < 1 || !(p.rate_hz > 0.0) || p.lasers_per_firing < 1) {
    throw std::invalid_argument(
        "LidarModel: rings, columns, lasers_per_firing and rate_hz must be positive");
  }
  if (!p.elevations_deg.empty() && static_cast<int>(p.elevations_deg.size()) != p.rings) {
    throw std::invalid_argument("LidarModel: elevations_deg must list one angle per ring");
  }
  if (p.cloud_layout != "velodyne" && p.cloud_layout != "ouster" && p.cloud_layout != "livox") {
    throw std::invalid_argument("LidarModel: cloud_layout must be velodyne, ouster or livox");
  }
  if (p.scan_pattern != "spinning" && p.scan_pattern != "livox") {
    throw std::invalid_argument("LidarModel: scan_pattern must be spinning or livox");
  }
  if (p.scan_pattern == "livox" &&
      !(p.point_rate_hz >= p.rate_hz && p.spin_hz > 0.0 && p.nod_hz > 0.0)) {
    throw std::invalid_argument(
        "LidarModel: a livox pattern needs point_rate_hz >= rate_hz and positive spin_hz, "
        "nod_hz");
  }
  // The firing order interleaves low and high lasers (VLP-16: -15, 1, -13, 3, ...; as rings
  // sorted by elevation 0, 8, 1, 9, ...; HDL-64E: lower laser k with upper laser k).
  const int half = (p.rings + 1) / 2;
  for (int i = 0; i < p.rings; ++i) firing_order_.push_back((i % 2 == 0) ? i / 2 : half + i / 2);
}

double LidarModel::elevationRad(int ring) const {
  if (!p_.elevations_deg.empty()) return p_.elevations_deg[ring] * kDeg;
  if (p_.rings == 1) return p_.min_elevation_deg * kDeg;
  return (p_.min_elevation_deg +
          (p_.max_elevation_deg - p_.min_elevation_deg) * ring / (p_.rings - 1)) *
         kDeg;
}

Measurement LidarModel::sweep(const Trajectory& traj, const World& world, double t_start) {
  if (p_.scan_pattern == "livox") return sweepNonRepetitive(traj, world, t_start);
  Measurement m;
  m.kind = SOD_MEAS_POINT_CLOUD;
  m.sensor = "lidar";
  m.t = toNs(t_start - p_.time_offset_s);
  const double period = 1.0 / p_.rate_hz, col_dt = period / p_.columns;
  const Eigen::Matrix3d R_B_L = p_.T_B_L.rotation.toRotationMatrix();
  std::vector<double> cos_el(p_.rings), sin_el(p_.rings);
  for (int r = 0; r < p_.rings; ++r) {
    cos_el[r] = std::cos(elevationRad(r));
    sin_el[r] = std::sin(elevationRad(r));
  }
  auto& cl = m.cloud;
  cl.xyz.reserve(3 * p_.columns * p_.rings);
  Eigen::Matrix3d R_W_L;
  Eigen::Vector3d o_W;
  for (int c = 0; c < p_.columns; ++c) {
    const double t_col = t_start + c * col_dt;
    const TrajectoryState s = traj.evaluate(t_col);
    // Clockwise spin seen from above, starting along +x_L.
    const double az = -2.0 * 3.14159265358979323846 * c / p_.columns;
    const double ca = std::cos(az), sa = std::sin(az);
    for (int i = 0; i < p_.rings; ++i) {
      const int ring = firing_order_[i];
      const int group = i / p_.lasers_per_firing;
      const double dt_fire = group * p_.laser_firing_dt_s;
      if (i % p_.lasers_per_firing == 0) {
        // The pose of this firing group. Within 35 us the first-order propagation of the
        // column pose is exact to ~1e-9 m.
        const Eigen::Matrix3d R_W_B =
            dt_fire == 0.0
                ? s.R_W_B
                : Eigen::Matrix3d(s.R_W_B * Eigen::AngleAxisd(s.omega_B.norm() * dt_fire,
                                                              s.omega_B.norm() > 0
                                                                  ? s.omega_B.normalized()
                                                                  : Eigen::Vector3d::UnitZ())
                                                .toRotationMatrix());
        const Eigen::Vector3d p_W_B = s.p_W + s.v_W * dt_fire;
        R_W_L = R_W_B * R_B_L;
        o_W = p_W_B + R_W_B * p_.T_B_L.translation;
      }
      const Eigen::Vector3d d_L(cos_el[ring] * ca, cos_el[ring] * sa, sin_el[ring]);
      castPoint(world, o_W, R_W_L, d_L, ring, std::llround((t_col + dt_fire - t_start) * 1e9), cl);
    }
  }
  return m;
}

void LidarModel::castPoint(const World& world, const Eigen::Vector3d& o_W,
                           const Eigen::Matrix3d& R_W_L, const Eigen::Vector3d& d_L, int ring,
                           int64_t time_offset_ns, PointCloudData& cl) {
  RayHit hit;
  const Eigen::Vector3d d_W = R_W_L * d_L;
  double range = std::numeric_limits<double>::infinity();
  double intensity = 0.0;
  if (world.cast(o_W, d_W, 1e-4, p_.max_range, hit)) {
    const double cos_inc = std::abs(hit.normal_W.dot(d_W));
    if (cos_inc >= p_.grazing_cos_min) {
      range = hit.distance + rng_.normal(p_.range_noise_sigma);
      const double refl = world.material(hit.material).lidar_reflectivity;
      intensity = std::clamp(255.0 * refl * (0.5 + 0.5 * cos_inc) + rng_.normal(2.0), 0.0, 255.0);
    }
  }
  // Obscurants return from the near field before the beam reaches the wall.
  if (p_.dust_return_probability > 0.0 && rng_.bernoulli(p_.dust_return_probability)) {
    const double rd = rng_.uniform(p_.dust_min_range, p_.dust_max_range);
    if (rd < range) {
      range = rd;
      intensity = rng_.uniform(1.0, 15.0);
    }
  }
  if (rng_.bernoulli(p_.dropout_probability)) return;
  if (!(range >= p_.min_range && range <= p_.max_range)) return;
  for (int a = 0; a < 3; ++a) cl.xyz.push_back(static_cast<float>(range * d_L[a]));
  cl.time_offset.push_back(time_offset_ns);
  cl.ring.push_back(static_cast<uint16_t>(ring));
  cl.intensity.push_back(static_cast<float>(std::round(intensity)));
}

Measurement LidarModel::sweepNonRepetitive(const Trajectory& traj, const World& world,
                                           double t_start) {
  Measurement m;
  m.kind = SOD_MEAS_POINT_CLOUD;
  m.sensor = "lidar";
  m.t = toNs(t_start - p_.time_offset_s);
  const double period = 1.0 / p_.rate_hz, dt = 1.0 / p_.point_rate_hz;
  const int64_t n = std::llround(period * p_.point_rate_hz);
  const Eigen::Matrix3d R_B_L = p_.T_B_L.rotation.toRotationMatrix();
  const double kTwoPi = 2.0 * 3.14159265358979323846;
  const double el0 = p_.min_elevation_deg * kDeg,
               el_span = (p_.max_elevation_deg - p_.min_elevation_deg) * kDeg;
  auto& cl = m.cloud;
  cl.xyz.reserve(3 * static_cast<size_t>(n));
  // The pose is evaluated every `step` points (100 us) and propagated to first order in between
  // (as for the spinning models' firing groups: exact to ~1e-9 m over that time).
  const int step = std::max(1, static_cast<int>(std::llround(1e-4 * p_.point_rate_hz)));
  TrajectoryState s;
  double t_pose = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    // The pattern runs on the sensor's own time, continuous over sweeps: the true time of point
    // i, not its index in the sweep, sets where it looks.
    const double t = t_start + i * dt;
    if (i % step == 0) {
      s = traj.evaluate(t);
      t_pose = t;
    }
    const int ring = static_cast<int>(i % p_.rings);
    const double az =
        kTwoPi * std::fmod(p_.spin_hz * t + static_cast<double>(ring) / p_.rings, 1.0);
    // Triangle wave in [0, 1]; laser r is r / rings of a turn and r / (4 rings) of a nod after
    // laser 0, so that the lasers' traces interleave instead of crossing at the same places.
    const double ph = std::fmod(p_.nod_hz * t + 0.25 * ring / p_.rings, 1.0);
    const double el = el0 + el_span * (ph < 0.5 ? 2.0 * ph : 2.0 - 2.0 * ph);
    const double tau = t - t_pose;
    const double w = s.omega_B.norm();
    const Eigen::Matrix3d R_W_B =
        tau == 0.0 || w == 0.0
            ? s.R_W_B
            : Eigen::Matrix3d(s.R_W_B *
                              Eigen::AngleAxisd(w * tau, s.omega_B / w).toRotationMatrix());
    const Eigen::Vector3d p_W_B = s.p_W + s.v_W * tau;
    const Eigen::Vector3d d_L(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                              std::sin(el));
    castPoint(world, p_W_B + R_W_B * p_.T_B_L.translation, R_W_B * R_B_L, d_L, ring,
              std::llround(i * dt * 1e9), cl);
  }
  return m;
}

double Environment::lightAt(const Eigen::Vector3d& p_W) const {
  for (const auto& z : zones) {
    if (z.region.contains(p_W)) return z.level;
  }
  return ambient_light;
}

CameraModel::CameraModel(const CameraParams& p, uint64_t seed) : p_(p), rng_(seed, "camera") {
  if (p.width < 1 || p.height < 1 || !(p.fx > 0) || !(p.fy > 0) || !(p.rate_hz > 0)) {
    throw std::invalid_argument("CameraModel: width, height, fx, fy and rate_hz must be > 0");
  }
  rays_C_.resize(static_cast<size_t>(p.width) * p.height);
  for (int v = 0; v < p.height; ++v) {
    for (int u = 0; u < p.width; ++u) {
      Eigen::Vector3d r;
      rays_C_[static_cast<size_t>(v) * p.width + u] =
          pixelRay(u, v, r) ? Eigen::Vector3f(r.cast<float>()) : Eigen::Vector3f::Zero();
    }
  }
}

bool CameraModel::pixelRay(double u, double v, Eigen::Vector3d& ray_C) const {
  const double x = (u - p_.cx) / p_.fx, y = (v - p_.cy) / p_.fy;
  if (p_.model == CameraParams::Model::kPinhole) {
    ray_C = Eigen::Vector3d(x, y, 1.0).normalized();
    return true;
  }
  // Equidistant fisheye: the normalised radius is the angle from the optical axis.
  const double theta = std::hypot(x, y);
  if (theta > p_.max_view_angle_deg * kDeg) return false;
  const double s = theta > 1e-12 ? std::sin(theta) / theta : 1.0;
  ray_C = Eigen::Vector3d(x * s, y * s, std::cos(theta));
  return true;
}

void CameraModel::renderRadiance(const World& world, const Environment& env,
                                 const Eigen::Matrix3d& R_W_C, const Eigen::Vector3d& p_W_C,
                                 std::vector<float>& radiance) const {
  radiance.assign(rays_C_.size(), 0.0f);
  const Eigen::Matrix3f R = R_W_C.cast<float>();
  auto render_rows = [&](int v0, int v1) {
    RayHit hit;
    for (int v = v0; v < v1; ++v) {
      for (int u = 0; u < p_.width; ++u) {
        const size_t idx = static_cast<size_t>(v) * p_.width + u;
        const Eigen::Vector3f& rc = rays_C_[idx];
        if (rc.squaredNorm() == 0.0f) continue;
        const Eigen::Vector3d d = (R * rc).cast<double>().normalized();
        double L, dist;
        if (world.cast(p_W_C, d, 1e-3, 1e4, hit)) {
          dist = hit.distance;
          const Eigen::Vector3d x = p_W_C + dist * d;
          const double albedo = world.material(hit.material).texture.evaluate(hit.u, hit.v);
          // Lambertian: ambient with a soft key direction (so walls differ), plus a carried light.
          const double key = std::max(0.0, hit.normal_W.dot(env.key_light_dir));
          double E = env.lightAt(x) * (0.6 + 0.4 * key);
          if (env.headlamp > 0.0) {
            const double fall =
                1.0 / (1.0 + (dist / env.headlamp_range) * (dist / env.headlamp_range));
            E += env.headlamp * std::max(0.0, -hit.normal_W.dot(d)) * fall;
          }
          L = albedo * E;
        } else {
          dist = std::numeric_limits<double>::infinity();
          L = env.sky_radiance;
        }
        if (env.haze_extinction > 0.0) {  // Koschmieder: attenuation plus airlight
          const double tr = std::exp(-env.haze_extinction * dist);
          L = L * tr + env.haze_airlight * (1.0 - tr);
        }
        radiance[idx] = static_cast<float>(L);
      }
    }
  };
  const int threads = std::clamp(p_.render_threads, 1, 16);
  if (threads == 1) {
    render_rows(0, p_.height);
    return;
  }
  std::vector<std::thread> pool;
  for (int k = 0; k < threads; ++k) {
    pool.emplace_back(render_rows, p_.height * k / threads, p_.height * (k + 1) / threads);
  }
  for (auto& th : pool) th.join();
}

Measurement CameraModel::frame(const Trajectory& traj, const World& world, const Environment& env,
                               double t_true) {
  const TrajectoryState s = traj.evaluate(t_true);
  const Eigen::Matrix3d R_W_C = s.R_W_B * p_.T_B_C.rotation.toRotationMatrix();
  const Eigen::Vector3d p_W_C = s.p_W + s.R_W_B * p_.T_B_C.translation;
  std::vector<float> L;
  renderRadiance(world, env, R_W_C, p_W_C, L);
  Measurement m;
  m.kind = SOD_MEAS_IMAGE;
  m.sensor = "camera";
  m.t = toNs(t_true - p_.time_offset_s);
  ImageData img;
  img.width = p_.width;
  img.height = p_.height;
  img.stride = p_.width;
  img.encoding = SOD_IMAGE_MONO8;
  img.data.resize(static_cast<size_t>(p_.width) * p_.height);
  const double g = p_.exposure_gain;
  const double read = p_.read_noise_dn * g;
  for (size_t i = 0; i < L.size(); ++i) {
    const double dn = 255.0 * g * L[i];
    // Shot noise variance grows with the signal (Poisson in electrons), read noise with the gain.
    const double sigma = std::sqrt(std::max(0.0, dn) * g * p_.dn_per_electron + read * read);
    const double val = dn + rng_.normal(sigma);
    img.data[i] = static_cast<uint8_t>(std::clamp(std::lround(val), 0L, 255L));
  }
  m.images.push_back(std::move(img));
  return m;
}

WheelModel::WheelModel(const WheelParams& p, uint64_t seed, double duration_s,
                       const std::vector<SlipInterval>* slip_override)
    : p_(p), rng_(seed, "wheel") {
  if (!(p.rate_hz > 0.0)) throw std::invalid_argument("WheelModel: rate_hz must be > 0");
  scale_ = rng_.normal(p.scale_error_sigma);
  yaw_scale_ = rng_.normal(p.yaw_scale_error_sigma);
  slips_ = drawIntervals(rng_, p.slip_events_per_minute, p.slip_min_s, p.slip_max_s,
                         p.slip_min_gain, p.slip_max_gain, duration_s);
  if (slip_override) slips_ = *slip_override;
}

Measurement WheelModel::sample(const Trajectory& traj, double t_true) {
  const TrajectoryState s = traj.evaluate(t_true);
  const Eigen::Matrix3d R_B_O = p_.T_B_O.rotation.toRotationMatrix();
  // Velocity of the O origin: v_O = R_B_O^T (R_W_B^T v_W + omega_B x t_B_O).
  const Eigen::Vector3d v_O =
      R_B_O.transpose() * (s.R_W_B.transpose() * s.v_W + s.omega_B.cross(p_.T_B_O.translation));
  const Eigen::Vector3d w_O = R_B_O.transpose() * s.omega_B;
  const SlipInterval* slip = findInterval(slips_, t_true);
  const double slip_gain = slip ? slip->gain : 0.0;
  Measurement m;
  m.kind = SOD_MEAS_WHEEL;
  m.sensor = "wheel";
  m.t = toNs(t_true - p_.time_offset_s);
  m.wheel.kind = SOD_WHEEL_BODY_TWIST;
  m.wheel.linear[0] =
      (1.0 + scale_) * (1.0 + slip_gain) * v_O.x() + rng_.normal(p_.speed_noise_sigma);
  m.wheel.angular[2] = (1.0 + yaw_scale_) * w_O.z() + rng_.normal(p_.yaw_rate_noise_sigma);
  // A skid turns the encoders' differential without turning the body [rad/s]. Added only when
  // set, so the drawn stretches (yaw_rate 0) leave the output bit for bit as it was.
  if (slip && slip->yaw_rate != 0.0) m.wheel.angular[2] += slip->yaw_rate;
  // Covariance of the white noise; lateral/vertical speed are the non-holonomic zeros (loose),
  // roll/pitch rates are not measured (huge). Slip and scale error are NOT in it (unknown to a
  // real driver).
  const double var[6] = {
      p_.speed_noise_sigma * p_.speed_noise_sigma,      0.1 * 0.1, 0.1 * 0.1, 1e6, 1e6,
      p_.yaw_rate_noise_sigma * p_.yaw_rate_noise_sigma};
  for (int i = 0; i < 6; ++i) m.wheel.covariance[i * 7] = var[i];
  return m;
}

Eigen::Matrix3d GnssParams::R_E_W() const {
  return Eigen::AngleAxisd(enu_yaw_deg * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

GnssModel::GnssModel(const GnssParams& p, uint64_t seed, double duration_s)
    : p_(p), rng_(seed, "gnss") {
  if (!(p.rate_hz > 0.0)) throw std::invalid_argument("GnssModel: rate_hz must be > 0");
  outages_ =
      drawIntervals(rng_, p.outages_per_minute, p.outage_min_s, p.outage_max_s, 0, 0, duration_s);
  for (int a = 0; a < 3; ++a) bias_[a] = rng_.normal(p.bias_sigma);
}

Measurement GnssModel::sample(const Trajectory& traj, double t_true) {
  // Gauss-Markov bias: b' = exp(-dt/tau) b + sqrt(1 - exp(-2 dt/tau)) sigma N (stationary sigma).
  if (last_t_ >= 0.0) {
    const double phi = std::exp(-(t_true - last_t_) / p_.bias_tau_s);
    const double q = p_.bias_sigma * std::sqrt(std::max(0.0, 1.0 - phi * phi));
    for (int a = 0; a < 3; ++a) bias_[a] = phi * bias_[a] + rng_.normal(q);
  }
  last_t_ = t_true;
  const Eigen::Vector3d white(rng_.normal(p_.horizontal_sigma), rng_.normal(p_.horizontal_sigma),
                              rng_.normal(p_.vertical_sigma));
  const TrajectoryState s = traj.evaluate(t_true);
  const Eigen::Vector3d p_W_G = s.p_W + s.R_W_B * p_.T_B_G.translation;
  const Eigen::Vector3d p_E = p_.R_E_W() * p_W_G + bias_ + white;
  Measurement m;
  m.kind = SOD_MEAS_GNSS;
  m.sensor = "gnss";
  m.t = toNs(t_true - p_.time_offset_s);
  if (findInterval(outages_, t_true)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    m.gnss.status = SOD_GNSS_NO_FIX;
    m.gnss.latitude_deg = m.gnss.longitude_deg = m.gnss.altitude_m = nan;
    m.gnss.covariance_type = SOD_GNSS_COV_UNKNOWN;
    return m;
  }
  const GeographicLib::LocalCartesian enu(p_.latitude_deg, p_.longitude_deg, p_.altitude_m);
  enu.Reverse(p_E.x(), p_E.y(), p_E.z(), m.gnss.latitude_deg, m.gnss.longitude_deg,
              m.gnss.altitude_m);
  m.gnss.status = SOD_GNSS_FIX;
  const double vh = p_.horizontal_sigma * p_.horizontal_sigma + p_.bias_sigma * p_.bias_sigma;
  const double vv = p_.vertical_sigma * p_.vertical_sigma + p_.bias_sigma * p_.bias_sigma;
  m.gnss.position_covariance[0] = vh;
  m.gnss.position_covariance[4] = vh;
  m.gnss.position_covariance[8] = vv;
  m.gnss.covariance_type = SOD_GNSS_COV_DIAGONAL_KNOWN;
  return m;
}

}  // namespace superodom::sim
