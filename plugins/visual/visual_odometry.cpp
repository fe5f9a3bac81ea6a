#include "visual_odometry.h"

#include <superodom/json_params.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <sstream>

namespace superodom::visual {
namespace jp = superodom::json_params;

namespace {

CameraParams readCamera(jp::Reader r) {
  CameraParams c;
  c.model =
      cameraModelFromName(r.oneOf("model", {"pinhole-radtan", "equidistant"}, "pinhole-radtan"));
  const auto res = r.require<std::array<double, 2>>("resolution");
  c.width = static_cast<int>(res[0]);
  c.height = static_cast<int>(res[1]);
  if (c.width <= 0 || c.height <= 0)
    throw jp::ParamError(r.pathOf("resolution"), "width and height must be positive");
  const auto k = r.require<std::array<double, 4>>("intrinsics");
  if (!(k[0] > 0) || !(k[1] > 0))
    throw jp::ParamError(r.pathOf("intrinsics"), "fx and fy must be positive");
  c.fx = k[0];
  c.fy = k[1];
  c.cx = k[2];
  c.cy = k[3];
  const auto d = r.get<std::array<double, 4>>("distortion", std::array<double, 4>{0, 0, 0, 0});
  for (int i = 0; i < 4; ++i) c.distortion[i] = d[i];
  r.finish();
  return c;
}

Eigen::Isometry3d toIsometry(const sod_pose& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quatFromXyzw(p.rotation).toRotationMatrix();
  T.translation() = Eigen::Vector3d(p.translation[0], p.translation[1], p.translation[2]);
  return T;
}

// One debug line per factor: "visual: <tag> t0 t1 tx ty tz qx qy qz qw c00 .. c55" (t [ns], T_B0_B1
// [m], covariance row-major over [dp_B0, dtheta]); `superodom run --verbose` prints it and
// tools/factor_errors.py compares it with the ground truth. 17 digits: the values as submitted.
std::string factorLine(const char* tag, const sod_factor& f) {
  std::string s =
      std::string("visual: ") + tag + " " + std::to_string(f.t0) + " " + std::to_string(f.t1);
  char b[32];
  const auto put = [&](double v) {
    std::snprintf(b, sizeof(b), " %.17g", v);
    s += b;
  };
  for (double v : f.translation) put(v);
  for (double v : f.rotation) put(v);
  for (double v : f.covariance) put(v);
  return s;
}

}  // namespace

Eigen::Matrix<double, 6, 6> inflateAlongTrack(const Eigen::Matrix<double, 6, 6>& C,
                                              const Eigen::Vector3d& t, double rho,
                                              double min_translation, bool conditional) {
  const double n = t.norm();
  if (!(rho > 0) || !(n >= min_translation) || !(n > 0)) return C;
  const Eigen::Vector3d u = t / n;
  const double f = (1 + rho) / (1 - rho);
  double var_u = u.dot(C.topLeftCorner<3, 3>() * u);
  if (conditional) {
    // 1 / (u6^T C^-1 u6), u6 = [u; 0]: by Sherman-Morrison the update below then scales the
    // information along u6 by 1 / f and leaves it unchanged on every direction C^-1-orthogonal
    // to it.
    const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(C);
    if (llt.info() != Eigen::Success) return C;
    Eigen::Matrix<double, 6, 1> u6 = Eigen::Matrix<double, 6, 1>::Zero();
    u6.head<3>() = u;
    const double info_u = u6.dot(llt.solve(u6));
    if (!(info_u > 0)) return C;
    var_u = 1 / info_u;
  }
  Eigen::Matrix<double, 6, 6> out = C;
  // Rank-one PSD update: u^T S' u = f u^T S u; v^T S' w = v^T S w for v, w orthogonal to u, and
  // the rotation block and the translation-rotation cross terms are unchanged.
  out.topLeftCorner<3, 3>() += ((f - 1) * var_u) * (u * u.transpose());
  return out;
}

VisualOdometryParams parseVisualParams(const std::string& params_json) {
  const nlohmann::json j = jp::parse(params_json, "params");
  jp::Reader r(j, "");
  VisualOdometryParams p;
  p.camera = readCamera(r.requireObject("camera"));
  if (r.has("camera_right")) p.camera_right = readCamera(r.requireObject("camera_right"));
  const auto pos = jp::Range::greaterThan(0);
  {
    auto f = r.object("front_end");
    auto& q = p.front_end;
    q.max_features = f.get<int>("max_features", q.max_features, jp::Range::atLeast(8));
    q.grid_cols = f.get<int>("grid_cols", q.grid_cols, jp::Range::atLeast(1));
    q.grid_rows = f.get<int>("grid_rows", q.grid_rows, jp::Range::atLeast(1));
    q.min_distance_px = f.get<int>("min_distance_px", q.min_distance_px, jp::Range::atLeast(1));
    q.quality_level = f.get<double>("quality_level", q.quality_level, jp::Range{0, 1});
    q.min_corner_response =
        f.get<double>("min_corner_response", q.min_corner_response, jp::Range::atLeast(0));
    q.klt_window_px = f.get<int>("klt_window_px", q.klt_window_px, jp::Range::atLeast(5));
    q.klt_pyramid_levels = f.get<int>("klt_pyramid_levels", q.klt_pyramid_levels, jp::Range{0, 6});
    q.ransac_threshold_px = f.get<double>("ransac_threshold_px", q.ransac_threshold_px, pos);
    q.stereo_max_epipolar = f.get<double>("stereo_max_epipolar_px", q.stereo_max_epipolar, pos);
    f.finish();
  }
  {
    auto b = r.object("back_end");
    auto& q = p.back_end;
    q.window_size = b.get<int>("window_size", q.window_size, jp::Range{2, 30});
    q.pixel_sigma = b.get<double>("pixel_sigma", q.pixel_sigma, pos);
    q.max_iterations = b.get<int>("max_iterations", q.max_iterations, jp::Range{1, 100});
    q.acc_random_walk = b.get<double>("acc_random_walk", q.acc_random_walk, pos);
    q.gyro_random_walk = b.get<double>("gyro_random_walk", q.gyro_random_walk, pos);
    q.outlier_px = b.get<double>("outlier_px", q.outlier_px, pos);
    q.max_output_sigma_translation =
        b.get<double>("max_output_sigma_translation", q.max_output_sigma_translation, pos);
    q.max_output_sigma_rotation =
        b.get<double>("max_output_sigma_rotation", q.max_output_sigma_rotation, pos);
    q.visual_only_estimate = b.get<bool>("visual_only_estimate", q.visual_only_estimate);
    q.share_track_information = b.get<bool>("share_track_information", q.share_track_information);
    q.along_track_correlation =
        b.get<double>("along_track_correlation", q.along_track_correlation, jp::Range{0, 0.95});
    q.along_track_min_translation = b.get<double>(
        "along_track_min_translation_m", q.along_track_min_translation, jp::Range::atLeast(0));
    q.along_track_conditional = b.get<bool>("along_track_conditional", q.along_track_conditional);
    b.finish();
  }
  {
    auto d = r.object("degradation");
    auto& q = p.degradation;
    q.min_brightness = d.get<double>("min_brightness", q.min_brightness, jp::Range{0, 255});
    q.max_brightness = d.get<double>("max_brightness", q.max_brightness, jp::Range{0, 255});
    q.min_contrast = d.get<double>("min_contrast", q.min_contrast, jp::Range::atLeast(0));
    q.good_contrast = d.get<double>("good_contrast", q.good_contrast, jp::Range::atLeast(0));
    q.min_features = d.get<int>("min_features", q.min_features, jp::Range::atLeast(8));
    q.good_features = d.get<int>("good_features", q.good_features, jp::Range::atLeast(8));
    q.good_reprojection_px = d.get<double>("good_reprojection_px", q.good_reprojection_px, pos);
    q.max_reprojection_px = d.get<double>("max_reprojection_px", q.max_reprojection_px, pos);
    q.recovery_frames = d.get<int>("recovery_frames", q.recovery_frames, jp::Range::atLeast(1));
    q.reinit_keyframes = d.get<int>("reinit_keyframes", q.reinit_keyframes, jp::Range{0, 100});
    q.reinit_at_start = d.get<bool>("reinit_at_start", q.reinit_at_start);
    d.finish();
  }
  {
    auto k = r.object("keyframes");
    auto& q = p.keyframes;
    q.min_parallax_px = k.get<double>("min_parallax_px", q.min_parallax_px, pos);
    q.min_tracked_ratio = k.get<double>("min_tracked_ratio", q.min_tracked_ratio, jp::Range{0, 1});
    q.max_interval_s = k.get<double>("max_interval_s", q.max_interval_s, pos);
    q.min_interval_s = k.get<double>("min_interval_s", q.min_interval_s, jp::Range::atLeast(0));
    q.align_to_lidar = k.get<bool>("align_to_lidar", q.align_to_lidar);
    q.max_lidar_offset_s =
        k.get<double>("max_lidar_offset_s", q.max_lidar_offset_s, jp::Range{0, 1});
    q.retime_state_covariance = k.get<bool>("retime_state_covariance", q.retime_state_covariance);
    q.align_only_shared_input = k.get<bool>("align_only_shared_input", q.align_only_shared_input);
    k.finish();
  }
  {
    auto l = r.object("lidar_depth");
    auto& q = p.lidar_depth;
    q.enabled = l.get<bool>("enabled", q.enabled);
    q.keep_sweeps = l.get<int>("keep_sweeps", q.keep_sweeps, jp::Range{1, 20});
    q.deskew_step_s = l.get<double>("deskew_step_s", q.deskew_step_s, jp::Range{1e-4, 0.1});
    q.search_radius_px = l.get<double>("search_radius_px", q.search_radius_px, pos);
    q.min_points = l.get<int>("min_points", q.min_points, jp::Range{3, 16});
    q.max_points = l.get<int>("max_points", q.max_points, jp::Range{3, 16});
    q.max_plane_rms = l.get<double>("max_plane_rms", q.max_plane_rms, pos);
    q.front_gap = l.get<double>("front_gap", q.front_gap, pos);
    q.range_sigma = l.get<double>("range_sigma", q.range_sigma, pos);
    q.relative_sigma = l.get<double>("relative_sigma", q.relative_sigma, jp::Range::atLeast(0));
    q.min_depth = l.get<double>("min_depth", q.min_depth, pos);
    q.max_depth = l.get<double>("max_depth", q.max_depth, pos);
    q.min_incidence_cos = l.get<double>("min_incidence_cos", q.min_incidence_cos, jp::Range{0, 1});
    if (q.max_points < q.min_points)
      throw jp::ParamError(l.pathOf("max_points"), "must be >= min_points");
    if (!(q.max_depth > q.min_depth))
      throw jp::ParamError(l.pathOf("max_depth"), "must be > min_depth");
    l.finish();
  }
  r.finish();
  return p;
}

ImageQuality measureImageQuality(const cv::Mat& gray) {
  cv::Scalar mean, stddev;
  cv::meanStdDev(gray, mean, stddev);
  return {mean[0], stddev[0]};
}

cv::Mat toGray(const sod_image_view& v) {
  cv::Mat out;
  toGray(v, &out);
  return out;
}

void toGray(const sod_image_view& v, cv::Mat* out_ptr) {
  cv::Mat& out = *out_ptr;
  if (!v.data || v.width == 0 || v.height == 0)
    throw PluginError("image view is empty", SOD_INVALID_ARGUMENT);
  const int w = static_cast<int>(v.width), h = static_cast<int>(v.height);
  uint8_t* data = const_cast<uint8_t*>(v.data);
  switch (v.encoding) {
    case SOD_IMAGE_MONO8:
      if (v.stride < v.width) throw PluginError("MONO8 stride < width", SOD_INVALID_ARGUMENT);
      cv::Mat(h, w, CV_8UC1, data, v.stride).copyTo(out);
      break;
    case SOD_IMAGE_BGR8:
    case SOD_IMAGE_RGB8:
      if (v.stride < 3 * v.width)
        throw PluginError("BGR8/RGB8 stride < 3*width", SOD_INVALID_ARGUMENT);
      cv::cvtColor(cv::Mat(h, w, CV_8UC3, data, v.stride), out,
                   v.encoding == SOD_IMAGE_BGR8 ? cv::COLOR_BGR2GRAY : cv::COLOR_RGB2GRAY);
      break;
    case SOD_IMAGE_MONO16:
      if (v.stride < 2 * v.width)
        throw PluginError("MONO16 stride < 2*width", SOD_INVALID_ARGUMENT);
      cv::Mat(h, w, CV_16UC1, data, v.stride).convertTo(out, CV_8U, 1.0 / 256.0);
      break;
    default:
      throw PluginError("unsupported image encoding " + std::to_string(v.encoding),
                        SOD_INVALID_ARGUMENT);
  }
}

VisualOdometry::VisualOdometry(const Host& host, const VisualOdometryParams& params)
    : host_(host), p_(params), cam0_(params.camera), depth_map_(params.lidar_depth) {
  reinitialising_ = p_.degradation.reinit_at_start;
  if (p_.camera_right) cam1_.emplace(*p_.camera_right);
  tracker_ = std::make_unique<FeatureTracker>(p_.front_end, cam0_);
}

void VisualOdometry::lazyInit(const std::string& sensor) {
  if (window_) {
    if (sensor != sensor_)
      throw PluginError("images from '" + sensor + "' but this instance tracks '" + sensor_ + "'",
                        SOD_INVALID_ARGUMENT);
    return;
  }
  sensor_ = sensor;
  T_B_C0_ = toIsometry(host_.extrinsic(sensor));
  window_ = std::make_unique<SlidingWindow>(p_.back_end, T_B_C0_, cam0_.focal());
  if (cam1_) {
    T_B_C1_ = toIsometry(host_.extrinsic(sensor + "/1"));
    window_->setStereo(*T_B_C1_);
  }
}

namespace {
// T_W_B(t) from the host's IMU odometry (the plugin's only source of motion between frames).
LidarDepthMap::PoseAt hostPoseAt(const Host& host) {
  return [&host](sod_time_ns t) -> std::optional<Eigen::Isometry3d> {
    sod_imu_state st;
    if (!host.predictState(t, &st)) return std::nullopt;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = quatFromXyzw(st.q_WB).toRotationMatrix();
    T.translation() = Eigen::Vector3d(st.p_W[0], st.p_W[1], st.p_W[2]);
    return T;
  };
}
}  // namespace

void VisualOdometry::onPointCloud(const std::string& sensor, const sod_point_cloud& cloud) {
  if (p_.keyframes.align_to_lidar && (sweep_stamps_.empty() || cloud.t > sweep_stamps_.back())) {
    sweep_stamps_.push_back(cloud.t);
    while (sweep_stamps_.size() > 64) sweep_stamps_.pop_front();
    flushHeld(cloud.t);
  }
  if (!p_.lidar_depth.enabled) return;
  if (cloud.num_points > 0 && !cloud.xyz)
    throw PluginError("point cloud from '" + sensor + "' has points but no xyz array",
                      SOD_INVALID_ARGUMENT);
  auto it = T_B_L_.find(sensor);
  if (it == T_B_L_.end()) it = T_B_L_.emplace(sensor, toIsometry(host_.extrinsic(sensor))).first;
  if (depth_map_.addSweep(cloud, it->second, hostPoseAt(host_)))
    ++counters_.sweeps;
  else
    host_.debug("visual: LiDAR sweep not kept (no IMU prediction over it yet)");
}

void VisualOdometry::setHealth(sod_health_state s, sod_time_ns t, const std::string& reason) {
  if (health_reported_ && s == health_ && reason == health_reason_) return;
  // Only state changes (and the first report) go to the host; other reasons of an unchanged
  // state are logged at debug level to keep the health history readable.
  // A new kind of failure (the text before ':') is a change worth recording too.
  const auto kind = [](const std::string& r) { return r.substr(0, r.find(':')); };
  if (health_reported_ && s == health_ &&
      (s != SOD_HEALTH_FAILED || kind(reason) == kind(health_reason_))) {
    health_reason_ = reason;
    host_.debug("visual: " + reason);
    return;
  }
  health_ = s;
  health_reason_ = reason;
  health_reported_ = true;
  host_.reportHealth(s, t, reason);
}

void VisualOdometry::onImage(const std::string& sensor, const sod_image_frame& frame) {
  if (frame.num_views < 1 || frame.num_views > 2)
    throw PluginError("image frame has " + std::to_string(frame.num_views) + " views (1 or 2)",
                      SOD_INVALID_ARGUMENT);
  lazyInit(sensor);
  ++counters_.frames;
  toGray(frame.views[0], &gray_);
  const cv::Mat& gray = gray_;
  if (gray.cols != cam0_.width() || gray.rows != cam0_.height())
    throw PluginError("image is " + std::to_string(gray.cols) + "x" + std::to_string(gray.rows) +
                          " but camera.resolution is " + std::to_string(cam0_.width()) + "x" +
                          std::to_string(cam0_.height()),
                      SOD_INVALID_ARGUMENT);
  const sod_time_ns t = frame.t;
  const ImageQuality iq = measureImageQuality(gray);
  const auto& d = p_.degradation;
  char buf[160];
  std::string fail;
  if (iq.brightness < d.min_brightness) {
    std::snprintf(buf, sizeof(buf), "too dark: mean intensity %.0f/255 (floor %.0f)", iq.brightness,
                  d.min_brightness);
    fail = buf;
  } else if (iq.brightness > d.max_brightness) {
    std::snprintf(buf, sizeof(buf), "overexposed: mean intensity %.0f/255 (ceiling %.0f)",
                  iq.brightness, d.max_brightness);
    fail = buf;
  } else if (iq.contrast < d.min_contrast) {
    std::snprintf(buf, sizeof(buf), "textureless: intensity std %.1f (floor %.1f)", iq.contrast,
                  d.min_contrast);
    fail = buf;
  }
  const auto& feats = fail.empty() ? tracker_->track(gray) : tracker_->features();
  if (fail.empty() && static_cast<int>(feats.size()) < d.min_features) {
    std::snprintf(buf, sizeof(buf), "too few features: %zu tracked (floor %d)", feats.size(),
                  d.min_features);
    fail = buf;
  }
  if (!fail.empty()) {
    // Unusable frame: no factor, drop the window so that nothing spans the outage.
    ++counters_.failed_frames;
    good_streak_ = 0;
    tracker_->reset();
    window_->reset();
    last_kf_t_.reset();
    last_kf_px_.clear();
    keyframes_since_reset_ = 0;
    depth_since_reset_ = false;
    reinitialising_ = true;
    setHealth(SOD_HEALTH_FAILED, t, fail);
    return;
  }
  ++good_streak_;

  // Keyframe selection: parallax, track count and maximum interval.
  bool is_kf = !last_kf_t_.has_value();
  if (!is_kf) {
    const double dt = (t - *last_kf_t_) * 1e-9;
    double sum = 0;
    int n = 0;
    for (const auto& f : feats) {
      auto it = last_kf_px_.find(f.id);
      if (it == last_kf_px_.end()) continue;
      sum += (f.px - it->second).norm();
      ++n;
    }
    const double parallax = n ? sum / n : 0.0;
    const double ratio = last_kf_px_.empty() ? 0.0 : static_cast<double>(n) / last_kf_px_.size();
    is_kf = dt >= p_.keyframes.min_interval_s &&
            (parallax >= p_.keyframes.min_parallax_px || ratio < p_.keyframes.min_tracked_ratio ||
             dt >= p_.keyframes.max_interval_s);
  }
  if (!is_kf) return;

  sod_imu_state st;
  if (!host_.predictState(t, &st)) {
    host_.debug("visual: no IMU prediction at keyframe time yet");
    return;
  }
  KeyframeInput kf;
  kf.t = t;
  kf.p_W = Eigen::Vector3d(st.p_W[0], st.p_W[1], st.p_W[2]);
  kf.q_WB = quatFromXyzw(st.q_WB);
  kf.v_W = Eigen::Vector3d(st.v_W[0], st.v_W[1], st.v_W[2]);
  kf.b_a = Eigen::Vector3d(st.b_a[0], st.b_a[1], st.b_a[2]);
  kf.b_g = Eigen::Vector3d(st.b_g[0], st.b_g[1], st.b_g[2]);
  kf.covariance = Eigen::Map<const Eigen::Matrix<double, 15, 15, Eigen::RowMajor>>(st.covariance);
  if (last_kf_t_ && window_->size() > 0) {
    sod_imu_delta dl;
    if (host_.preintegrate(*last_kf_t_, t, &dl)) {
      const ImuDelta m = toImuDelta(dl);
      if (m.dt > 0 && m.covariance.allFinite()) kf.imu_from_previous = m;
    }
  }
  if (cam1_ && frame.num_views == 2) {
    toGray(frame.views[1], &gray_right_);
    tracker_->matchStereo(gray_right_, *cam1_, T_B_C0_.inverse() * *T_B_C1_);
  }
  // LiDAR depth: the local depth map projected into this keyframe's camera.
  const bool with_depth = depth_map_.sweeps() > 0 &&
                          depth_map_.prepare(t, T_B_C0_, cam0_.focal(), hostPoseAt(host_)) > 0;
  // Product (ABI 1.2) "features": every tracked feature with a depth (LiDAR prior, else
  // stereo) as a point in C0 at t, p_C0 = z * (m_x, m_y, 1); built only when consumed.
  std::vector<float> feature_xyz;
  const bool publish_features = host_.wantsProduct("features");
  auto addFeaturePoint = [&](const Eigen::Vector2d& m, double z) {
    if (!publish_features || !(z > 0) || !std::isfinite(z)) return;
    feature_xyz.push_back(static_cast<float>(z * m.x()));
    feature_xyz.push_back(static_cast<float>(z * m.y()));
    feature_xyz.push_back(static_cast<float>(z));
  };
  for (const auto& f : tracker_->features()) {
    FeatureObservation o;
    o.id = f.id;
    o.m = f.m;
    o.has_stereo = f.has_stereo;
    o.m_right = f.m_right;
    if (with_depth) {
      if (const auto d = depth_map_.depthOf(f.m)) {
        o.has_depth_prior = true;
        o.depth = d->depth;
        o.depth_sigma = d->sigma;
        ++counters_.depth_priors;
      }
    }
    if (o.has_depth_prior)
      addFeaturePoint(f.m, o.depth);
    else if (f.has_stereo)
      addFeaturePoint(f.m, f.stereo_depth);
    kf.features.push_back(o);
  }
  if (!feature_xyz.empty())
    host_.publishPointCloud("features", sensor_, t, feature_xyz.data(),
                            static_cast<uint32_t>(feature_xyz.size() / 3));
  WindowResult res = window_->addKeyframe(kf);
  ++counters_.keyframes;
  ++keyframes_since_reset_;
  tracker_->removeFeatures(res.outliers);
  last_kf_t_ = t;
  last_kf_px_.clear();
  for (const auto& f : tracker_->features()) last_kf_px_[f.id] = f.px;
  counters_.last_reprojection_rms_px = res.reprojection_rms_px;
  counters_.last_depth_priors = res.num_depth_priors;
  counters_.last_information_reuse = res.information_reuse;

  // Degradation: inflate the covariance for few features, low contrast, large residuals.
  double inflation = 1.0;
  std::ostringstream why;
  const int n = static_cast<int>(tracker_->features().size());
  if (n < d.good_features) {
    inflation *= std::pow(static_cast<double>(d.good_features) / n, 2);
    why << "few features (" << n << ") ";
  }
  if (iq.contrast < d.good_contrast) {
    inflation *= std::pow(d.good_contrast / iq.contrast, 2);
    why << "low contrast (std " << static_cast<int>(iq.contrast) << ") ";
  }
  if (res.reprojection_rms_px > d.max_reprojection_px) {
    std::snprintf(buf, sizeof(buf), "reprojection rms %.2f px (ceiling %.2f)",
                  res.reprojection_rms_px, d.max_reprojection_px);
    setHealth(SOD_HEALTH_FAILED, t, buf);
    good_streak_ = 0;
    return;
  }
  if (res.reprojection_rms_px > d.good_reprojection_px) {
    inflation *= std::pow(res.reprojection_rms_px / d.good_reprojection_px, 2);
    why << "reprojection rms " << res.reprojection_rms_px << " px ";
  }
  counters_.last_inflation = inflation;
  if (health_ == SOD_HEALTH_FAILED && health_reported_ && good_streak_ < d.recovery_frames) return;
  if (reinitialising_ && keyframes_since_reset_ < d.reinit_keyframes) {
    setHealth(SOD_HEALTH_DEGRADED, t,
              "re-initialising: " + std::to_string(keyframes_since_reset_) + "/" +
                  std::to_string(d.reinit_keyframes) + " keyframes in the new window");
    ++counters_.held_factors;
    return;
  }
  reinitialising_ = false;
  if (inflation > 1.0)
    setHealth(SOD_HEALTH_DEGRADED, t,
              "covariance x" + std::to_string(inflation).substr(0, 6) + ": " + why.str());
  else
    setHealth(SOD_HEALTH_OK, t, "tracking " + std::to_string(n) + " features");
  if (!res.has_relative_pose) return;

  sod_factor f = makeFactor(SOD_FACTOR_RELATIVE_POSE);
  f.t0 = res.t0;
  f.t1 = res.t1;
  // A LiDAR depth prior in the window, now or since its last reset (through the marginalisation
  // prior): the factor's scale comes from the sweeps the LiDAR plugin also registers, so it is
  // marked for weighting.shared_information. Marking only windows with a depth prior in the
  // current keyframes left dark_room at 5.33 mm (5 seeds), this at 5.27 (lio 5.26).
  if (res.num_depth_priors > 0) depth_since_reset_ = true;
  if (depth_since_reset_) f.flags |= SOD_FACTOR_FLAG_SHARED_INPUT;
  const Eigen::Quaterniond q(res.T_B0_B1.linear());
  for (int i = 0; i < 3; ++i) f.translation[i] = res.T_B0_B1.translation()[i];
  f.rotation[0] = q.x();
  f.rotation[1] = q.y();
  f.rotation[2] = q.z();
  f.rotation[3] = q.w();
  Eigen::Matrix<double, 6, 6> C = inflateAlongTrack(
      res.covariance * inflation, res.T_B0_B1.translation(), p_.back_end.along_track_correlation,
      p_.back_end.along_track_min_translation, p_.back_end.along_track_conditional);
  C = 0.5 * (C + C.transpose()).eval();
  Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(C);
  if (!C.allFinite() || llt.info() != Eigen::Success) {
    host_.warn("visual: relative-pose covariance not positive definite; factor withheld");
    return;
  }
  Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(f.covariance) = C;
  emit(f, t);
}

void VisualOdometry::emit(const sod_factor& f, sod_time_ns now) {
  if (!p_.keyframes.align_to_lidar || sweep_stamps_.empty()) {
    submit(f);
    return;
  }
  const bool retime =
      !p_.keyframes.align_only_shared_input || (f.flags & SOD_FACTOR_FLAG_SHARED_INPUT) != 0;
  held_.push_back({f, now, retime});
  flushHeld(now);
}

std::optional<sod_time_ns> VisualOdometry::nearestSweep(sod_time_ns t, sod_time_ns now) const {
  const auto max_off = static_cast<sod_time_ns>(p_.keyframes.max_lidar_offset_s * 1e9);
  const auto hi = std::lower_bound(sweep_stamps_.begin(), sweep_stamps_.end(), t);
  // Wait for a sweep at or after t (delivered up to a sweep period plus its span after t); a
  // LiDAR that has gone quiet for kSweepWait leaves the factor at its image time.
  constexpr sod_time_ns kSweepWait = 250'000'000;
  if (hi == sweep_stamps_.end() && now < t + kSweepWait) return std::nullopt;
  sod_time_ns best = t, best_d = max_off + 1;
  if (hi != sweep_stamps_.end() && *hi - t < best_d) best = *hi, best_d = *hi - t;
  if (hi != sweep_stamps_.begin() && t - *(hi - 1) < best_d) best = *(hi - 1), best_d = t - best;
  return best_d <= max_off ? best : t;
}

void VisualOdometry::flushHeld(sod_time_ns now) {
  // In order: the factors form a chain, and the host wants them in time order.
  while (!held_.empty()) {
    sod_factor f = held_.front().f;
    if (!held_.front().retime) {
      held_.pop_front();
      submit(f);
      continue;
    }
    const auto s0 = nearestSweep(f.t0, now), s1 = nearestSweep(f.t1, now);
    if (!s0 || !s1) return;
    held_.pop_front();
    // Two keyframes nearest to the same sweep: the factor between them would span no time at
    // the core's nodes; the chain stays contiguous (the next factor starts at that sweep).
    if (*s1 <= *s0) continue;
    if (*s0 != f.t0 || *s1 != f.t1) {
      host_.debug(factorLine("factor before retiming", f));
      if (!retime(&f, *s0, *s1)) {
        host_.debug("visual: no IMU prediction to move a factor onto the LiDAR stamps");
        continue;
      }
      ++counters_.aligned_factors;
    }
    submit(f);
  }
}

void VisualOdometry::submit(const sod_factor& f) {
  host_.debug(factorLine("factor", f));
  if (host_.submit(f) == SOD_OK) ++counters_.factors;
}

Eigen::Matrix<double, 6, 6> retimeJacobian(const Eigen::Isometry3d& A, const Eigen::Isometry3d& T,
                                           const Eigen::Isometry3d& B) {
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
  J.topLeftCorner<3, 3>() = A.linear();
  J.topRightCorner<3, 3>() = -A.linear() * T.linear() * skew(Eigen::Vector3d(B.translation()));
  J.bottomRightCorner<3, 3>() = B.linear().transpose();
  return J;
}

ImuDelta toImuDelta(const sod_imu_delta& dl) {
  ImuDelta m;
  m.dt = (dl.t1 - dl.t0) * 1e-9;
  m.alpha = Eigen::Vector3d(dl.alpha);
  m.beta = Eigen::Vector3d(dl.beta);
  m.gamma = quatFromXyzw(dl.gamma);
  m.gravity_W = Eigen::Vector3d(dl.gravity_W);
  m.bias_a = Eigen::Vector3d(dl.bias_a);
  m.bias_g = Eigen::Vector3d(dl.bias_g);
  m.covariance = Eigen::Map<const Eigen::Matrix<double, 9, 9, Eigen::RowMajor>>(dl.covariance);
  using M3 = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>;
  m.dalpha_dba = M3(dl.d_alpha_d_ba);
  m.dalpha_dbg = M3(dl.d_alpha_d_bg);
  m.dbeta_dba = M3(dl.d_beta_d_ba);
  m.dbeta_dbg = M3(dl.d_beta_d_bg);
  m.dgamma_dbg = M3(dl.d_gamma_d_bg);
  return m;
}

namespace {
// Right Jacobian of SO(3) at c: Exp(c + d) ~ Exp(c) Exp(Jr(c) d).
Eigen::Matrix3d rightJacobian(const Eigen::Vector3d& c) {
  const double n = c.norm();
  const Eigen::Matrix3d S = skew(c);
  if (n < 1e-8) return Eigen::Matrix3d::Identity() - 0.5 * S;
  return Eigen::Matrix3d::Identity() - (1 - std::cos(n)) / (n * n) * S +
         (n - std::sin(n)) / (n * n * n) * S * S;
}
}  // namespace

ImuPiece imuPiece(const Eigen::Matrix3d& R_WA, const Eigen::Vector3d& v_W,
                  const Eigen::Vector3d& b_a, const Eigen::Vector3d& b_g, const ImuDelta& d) {
  const double dt = d.dt;
  const Eigen::Vector3d w = v_W * dt + 0.5 * d.gravity_W * dt * dt;
  const Eigen::Vector3d dba = b_a - d.bias_a, dbg = b_g - d.bias_g;
  const Eigen::Vector3d c = d.dgamma_dbg * dbg;
  ImuPiece p;
  p.T.linear() = (d.gamma * expQuat<double>(c)).normalized().toRotationMatrix();
  p.T.translation() = R_WA.transpose() * w + d.alpha + d.dalpha_dba * dba + d.dalpha_dbg * dbg;
  // t: R_WA Exp(dtheta) moves R_WA^T w by [R_WA^T w]x dtheta; v, b_a, b_g enter linearly.
  p.J_state.block<3, 3>(0, 0) = skew(Eigen::Vector3d(R_WA.transpose() * w));
  p.J_state.block<3, 3>(0, 3) = R_WA.transpose() * dt;
  p.J_state.block<3, 3>(0, 6) = d.dalpha_dba;
  p.J_state.block<3, 3>(0, 9) = d.dalpha_dbg;
  // R = gamma Exp(Jg (b_g - b_lin)): d/db_g on the right through the right Jacobian.
  p.J_state.block<3, 3>(3, 9) = rightJacobian(c) * d.dgamma_dbg;
  p.noise = d.covariance.topLeftCorner<6, 6>();  // [alpha, gamma]
  return p;
}

Matrix12d imuTransition(const Eigen::Matrix3d& R_WA, const ImuDelta& d,
                        Eigen::Matrix<double, 12, 6>* noise_map) {
  Matrix12d F = Matrix12d::Identity();
  const Eigen::Matrix3d G = d.gamma.toRotationMatrix();
  F.block<3, 3>(0, 0) = G.transpose();
  F.block<3, 3>(0, 9) = d.dgamma_dbg;
  F.block<3, 3>(3, 0) = -R_WA * skew(d.beta);
  F.block<3, 3>(3, 6) = R_WA * d.dbeta_dba;
  F.block<3, 3>(3, 9) = R_WA * d.dbeta_dbg;
  if (noise_map) {
    noise_map->setZero();
    noise_map->block<3, 3>(0, 0).setIdentity();  // gamma's noise on the attitude at b
    noise_map->block<3, 3>(3, 3) = R_WA;         // beta's on the velocity (in W)
  }
  return F;
}

Eigen::Matrix<double, 6, 6> composeJacobianA(const Eigen::Isometry3d& A,
                                             const Eigen::Isometry3d& TB) {
  // (R_A Exp(phi), t_A + dt) TB: translation t' + dt - R_A [t_TB]x phi, rotation R' Exp(R_TB^T
  // phi).
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
  J.topLeftCorner<3, 3>().setIdentity();
  J.topRightCorner<3, 3>() = -A.linear() * skew(Eigen::Vector3d(TB.translation()));
  J.bottomRightCorner<3, 3>() = TB.linear().transpose();
  return J;
}

Eigen::Matrix<double, 6, 6> composeJacobianB(const Eigen::Isometry3d& AT) {
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Identity();
  J.topLeftCorner<3, 3>() = AT.linear();
  return J;
}

Eigen::Matrix<double, 6, 6> inverseJacobian(const Eigen::Isometry3d& P) {
  // (R Exp(phi), t + dt)^-1 = (R^T Exp(-R phi), -R^T t - R^T dt - [R^T t]x phi).
  const Eigen::Matrix3d Rt = P.linear().transpose();
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
  J.topLeftCorner<3, 3>() = -Rt;
  J.topRightCorner<3, 3>() = -skew(Eigen::Vector3d(Rt * P.translation()));
  J.bottomRightCorner<3, 3>() = -P.linear();
  return J;
}

Eigen::Matrix<double, 6, 6> retimeCovariance(const ImuPiece piece[2],
                                             const Eigen::Matrix<double, 6, 6> K[2],
                                             const Matrix12d& P0, const Matrix12d& Phi,
                                             const Matrix12d& Q01) {
  using M612 = Eigen::Matrix<double, 6, 12>;
  const M612 M0 = K[0] * piece[0].J_state, M1 = K[1] * piece[1].J_state;
  // x_1 = Phi x_0 + w: the factor's error M0 x_0 + M1 x_1 = (M0 + M1 Phi) x_0 + M1 w.
  const M612 G = M0 + M1 * Phi;
  Eigen::Matrix<double, 6, 6> S = G * P0 * G.transpose() + M1 * Q01 * M1.transpose();
  for (int e = 0; e < 2; ++e) S += K[e] * piece[e].noise * K[e].transpose();
  return S;
}

std::optional<Eigen::Isometry3d> VisualOdometry::imuMotion(sod_time_ns a, sod_time_ns b,
                                                           double* var_v, double* var_bg,
                                                           sod_imu_state* x_out,
                                                           ImuDelta* d_out) const {
  // T_Ba_Bb from the host's preintegration over [a, b] and the predicted state at a alone
  // (Forster eq. 33-35 solved for the relative pose): t = R_a^T (v_a dt + g dt^2 / 2) + alpha,
  // R = gamma. Two predicted poses at a and b would not do: the host's history before and
  // after a window solve are different propagations, and their difference is not motion.
  sod_imu_state x;
  sod_imu_delta d;
  if (b <= a || !host_.predictState(a, &x) || !host_.preintegrate(a, b, &d)) return std::nullopt;
  const double dt = (d.t1 - d.t0) * 1e-9;
  const Eigen::Matrix3d R_WA = quatFromXyzw(x.q_WB).toRotationMatrix();
  const Eigen::Vector3d v(x.v_W[0], x.v_W[1], x.v_W[2]), g(d.gravity_W);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quatFromXyzw(d.gamma).toRotationMatrix();
  T.translation() = R_WA.transpose() * (v * dt + 0.5 * g * dt * dt) + Eigen::Vector3d(d.alpha);
  // Uncertainty of the piece: the predicted velocity [m/s] and gyro bias [rad/s] variances.
  *var_v = *var_bg = 0;
  for (int i = 0; i < 3; ++i) {
    *var_v += x.covariance[(6 + i) * 15 + 6 + i] / 3;
    *var_bg += x.covariance[(12 + i) * 15 + 12 + i] / 3;
  }
  if (!T.matrix().allFinite() || !(*var_v >= 0) || !(*var_bg >= 0)) return std::nullopt;
  if (x_out) *x_out = x;
  if (d_out) *d_out = toImuDelta(d);
  return T;
}

bool VisualOdometry::retime(sod_factor* f, sod_time_ns s0, sod_time_ns s1) const {
  // T_B(s0)_B(s1) = T_Bs0_Bt0 T_Bt0_Bt1 T_Bt1_Bs1; the end pieces are the IMU's motion over at
  // most max_lidar_offset_s, each integrated forward from the earlier of its two times.
  double var_v[2], var_bg[2];
  sod_imu_state xs[2];
  ImuDelta ds[2];
  bool inverted[2] = {false, false}, identity[2] = {false, false};
  sod_time_ns start[2] = {0, 0};
  const auto piece = [&](sod_time_ns from, sod_time_ns to,
                         int e) -> std::optional<Eigen::Isometry3d> {
    if (from == to) {
      var_v[e] = var_bg[e] = 0;
      identity[e] = true;
      start[e] = from;
      return Eigen::Isometry3d::Identity();
    }
    if (from < to) {
      start[e] = from;
      return imuMotion(from, to, &var_v[e], &var_bg[e], &xs[e], &ds[e]);
    }
    start[e] = to;
    inverted[e] = true;
    const auto T = imuMotion(to, from, &var_v[e], &var_bg[e], &xs[e], &ds[e]);
    if (!T) return std::nullopt;
    return T->inverse();
  };
  const sod_time_ns ts[4] = {f->t0, s0, f->t1, s1};
  const auto Ao = piece(s0, f->t0, 0), Bo = piece(f->t1, s1, 1);
  if (!Ao || !Bo) return false;
  const Eigen::Isometry3d A = *Ao, B = *Bo;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quatFromXyzw(f->rotation).toRotationMatrix();
  T.translation() = Eigen::Vector3d(f->translation[0], f->translation[1], f->translation[2]);
  const Eigen::Isometry3d T_new = A * T * B;
  // Covariance over the ABI tangent [dp_B0, dtheta] (translation additive in B0, rotation on
  // the right): T' = A T B with T = (R Exp(dtheta), t + dp) gives dp' = R_A dp - R_A R [t_B]x
  // dtheta and dtheta' = R_B^T dtheta.
  using M6 = Eigen::Matrix<double, 6, 6>;
  const M6 J = retimeJacobian(A, T, B);
  const Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> C(f->covariance);
  M6 C_new = J * C * J.transpose();
  if (p_.keyframes.retime_state_covariance) {
    // The pieces' own uncertainty from the host's predicted state (attitude, velocity, biases)
    // and the preintegration noise, carried through the pieces' Jacobians; the state errors at
    // the two ends are one error carried by the IMU transition between the ends.
    ImuPiece pc[2];
    M6 K[2] = {M6::Zero(), M6::Zero()};
    for (int e = 0; e < 2; ++e) {
      if (identity[e]) continue;
      const Eigen::Matrix3d R = quatFromXyzw(xs[e].q_WB).toRotationMatrix();
      const Eigen::Vector3d v(xs[e].v_W[0], xs[e].v_W[1], xs[e].v_W[2]);
      pc[e] = imuPiece(R, v, ds[e].bias_a, ds[e].bias_g, ds[e]);
      const Eigen::Isometry3d forward = inverted[e] ? (e == 0 ? A : B).inverse() : (e == 0 ? A : B);
      const M6 Kc = e == 0 ? composeJacobianA(A, T * B) : composeJacobianB(A * T);
      K[e] = inverted[e] ? (Kc * inverseJacobian(forward)).eval() : Kc;
    }
    const int ref = identity[0] ? 1 : 0;  // the state whose covariance the error is expressed in
    const Eigen::Map<const Eigen::Matrix<double, 15, 15, Eigen::RowMajor>> P15(xs[ref].covariance);
    const Matrix12d P0 = P15.bottomRightCorner<12, 12>();
    Matrix12d Phi = Matrix12d::Identity(), Q01 = Matrix12d::Zero();
    if (!identity[0] && !identity[1]) {
      sod_imu_delta dl;
      if (!host_.preintegrate(start[0], start[1], &dl)) return false;
      const ImuDelta d01 = toImuDelta(dl);
      Eigen::Matrix<double, 12, 6> N;
      Phi = imuTransition(quatFromXyzw(xs[0].q_WB).toRotationMatrix(), d01, &N);
      Q01 = N * d01.covariance.bottomRightCorner<6, 6>() * N.transpose();
    }
    C_new += retimeCovariance(pc, K, P0, Phi, Q01);
  } else {
    // The end pieces' own uncertainty: the predicted velocity's sigma [m/s] times the shift, and
    // the gyro bias sigma [rad/s] times the shift, at each end.
    for (int e = 0; e < 2; ++e) {
      const double dt = std::abs(static_cast<double>(ts[2 * e + 1] - ts[2 * e])) * 1e-9;
      C_new.topLeftCorner<3, 3>() += Eigen::Matrix3d::Identity() * var_v[e] * dt * dt;
      C_new.bottomRightCorner<3, 3>() += Eigen::Matrix3d::Identity() * var_bg[e] * dt * dt;
    }
  }
  C_new = 0.5 * (C_new + C_new.transpose()).eval();
  if (!C_new.allFinite()) return false;
  f->t0 = s0;
  f->t1 = s1;
  const Eigen::Quaterniond q(T_new.linear());
  for (int i = 0; i < 3; ++i) f->translation[i] = T_new.translation()[i];
  f->rotation[0] = q.x();
  f->rotation[1] = q.y();
  f->rotation[2] = q.z();
  f->rotation[3] = q.w();
  Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(f->covariance) = C_new;
  return true;
}

}  // namespace superodom::visual
