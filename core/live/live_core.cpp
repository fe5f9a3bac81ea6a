#include "core/live/live_core.h"

#include <sensor_msgs/point_cloud2_iterator.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "core/host/plugin_host.h"
#include "core/io/ros_message_convert.h"
#include "core/ros1/ros_covariance.h"

namespace superodom::live {
namespace {

using json = nlohmann::json;
namespace rt = superodom::runtime;
using ros1::ImuOrderGate;

// Arrival and callback entry of the IMU sample being pushed on this thread (0: none), for the
// latency: the pipeline emits the sample's state synchronously on the pushing thread.
thread_local int64_t t_imu_arrival_ns = 0;
thread_local int64_t t_imu_callback_ns = 0;

ros::Time rosTime(int64_t ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(std::max<int64_t>(0, ns)));
  return t;
}

double seconds(int64_t ns) { return static_cast<double>(ns) * 1e-9; }

std::string fmt(double v, int digits = 3) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

// The message kinds a sensor may carry follow from the measurement kinds its plugins consume
// (their descriptors), so that a topic of the wrong type is refused by name instead of being
// passed on as a generic payload no plugin reads.
std::vector<MsgKind> kindsFor(uint32_t consumes) {
  if (consumes & SOD_MEAS_GENERIC) return {};  // any type: serialised payload
  std::vector<MsgKind> k;
  if (consumes & SOD_MEAS_IMU) k.push_back(MsgKind::kImu);
  if (consumes & SOD_MEAS_POINT_CLOUD) k.push_back(MsgKind::kPointCloud2);
  if (consumes & SOD_MEAS_IMAGE) k.push_back(MsgKind::kImage);
  if (consumes & SOD_MEAS_WHEEL) {
    k.push_back(MsgKind::kOdometry);
    k.push_back(MsgKind::kTwistStamped);
  }
  if (consumes & SOD_MEAS_GNSS) k.push_back(MsgKind::kNavSatFix);
  return k;
}

}  // namespace

int64_t steadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// ------------------------------------------------------------------ input queue
void LiveCore::InputQueue::push(Queued q) {
  {
    std::lock_guard<std::mutex> lk(mu_);
    if (closed_) return;
    size_t& n = per_topic_[q.topic];
    if (n >= cap_) {
      for (auto it = items_.begin(); it != items_.end(); ++it) {
        if (it->topic != q.topic) continue;
        items_.erase(it);
        --n;
        ++q.topic->dropped_queue;
        break;
      }
    }
    ++n;
    items_.push_back(std::move(q));
  }
  cv_.notify_one();
}

bool LiveCore::InputQueue::pop(Queued* out) {
  std::unique_lock<std::mutex> lk(mu_);
  cv_.wait(lk, [&] { return closed_ || !items_.empty(); });
  if (items_.empty()) return false;
  *out = std::move(items_.front());
  items_.pop_front();
  --per_topic_[out->topic];
  ++busy_;
  return true;
}

void LiveCore::InputQueue::done() {
  std::lock_guard<std::mutex> lk(mu_);
  --busy_;
  idle_cv_.notify_all();
}

size_t LiveCore::InputQueue::clear() {
  std::lock_guard<std::mutex> lk(mu_);
  const size_t n = items_.size();
  for (auto& q : items_) ++q.topic->dropped_reset;
  items_.clear();
  per_topic_.clear();
  return n;
}

void LiveCore::InputQueue::drain() {
  std::unique_lock<std::mutex> lk(mu_);
  idle_cv_.wait(lk, [&] { return items_.empty() && busy_ == 0; });
}

void LiveCore::InputQueue::close() {
  {
    std::lock_guard<std::mutex> lk(mu_);
    closed_ = true;
  }
  cv_.notify_all();
}

// ------------------------------------------------------------------ the core
LiveCore::LiveCore(const LiveOptions& opt, const Deployment& d, LiveTransport& transport,
                   std::ostream& out, std::ostream& err)
    : opt_(opt),
      d_(d),
      ros_(d.source.ros),
      tx_(transport),
      out_(out),
      err_(err),
      imu_gate_(static_cast<int64_t>(ros_.clock_jump_back_s * 1e9)),
      clock_jump_(static_cast<int64_t>(ros_.clock_jump_back_s * 1e9)),
      imu_stale_ns_(static_cast<int64_t>(ros_.stale_timeout_s * 1e9)),
      input_(ros_.queue_size) {
  imu_offset_ns_ = static_cast<int64_t>(std::llround(d.imu.time_offset_s * 1e9));
}

LiveCore::~LiveCore() {
  input_.close();
  if (worker_.joinable()) worker_.join();
}

void LiveCore::log(const std::string& line) {
  std::lock_guard<std::mutex> lk(log_mu_);
  err_ << line << "\n" << std::flush;
}

void LiveCore::event(int64_t t, const std::string& module, const std::string& state,
                     const std::string& reason) {
  rt::HealthEvent e;
  e.t = t;
  e.module = module;
  e.state = state;
  e.reason = reason;
  {
    std::lock_guard<std::mutex> lk(stats_mu_);
    if (events_.size() < 1000)
      events_.push_back(e);
    else
      ++events_dropped_;
    latest_health_[module] = e;
  }
  diagnostics_due_ = true;
  log(opt_.log_prefix + ": " + module + " " + state + ": " + reason);
}

std::string LiveCore::typeWords(const std::vector<MsgKind>& kinds) const {
  std::string s;
  for (size_t i = 0; i < kinds.size(); ++i) s += (i ? " or " : "") + tx_.typeName(kinds[i]);
  return s;
}

void LiveCore::buildTopics() {
  // The kinds each sensor's plugins consume, from their descriptors.
  std::map<std::string, uint32_t> kinds;
  for (const auto& p : d_.plugins) {
    if (!p.enabled) continue;
    auto lib = PluginLibrary::load(resolvePlugin(p.library, d_.plugin_paths));
    for (const auto& in : p.inputs) kinds[in] |= lib->descriptor().consumes;
  }
  for (const auto& [left, right] : d_.source.stereo_pairs) stereo_left_of_right_[right] = left;
  std::vector<std::unique_ptr<LiveTopic>> others;
  for (const auto& [name, sensor] : d_.source.topics) {
    auto t = std::make_unique<LiveTopic>();
    t->name = name;
    t->sensor = sensor;
    t->is_imu = sensor == d_.imu.sensor;
    t->stale = ros1::StaleTracker(static_cast<int64_t>(ros_.stale_timeout_s * 1e9));
    const auto s = d_.sensors.find(sensor);
    if (s != d_.sensors.end()) t->offset_ns = static_cast<int64_t>(s->second.time_offset_s * 1e9);
    if (t->is_imu) {
      t->accepted = {MsgKind::kImu};
      t->offset_ns = imu_offset_ns_;
    } else {
      uint32_t k = kinds.count(sensor) ? kinds[sensor] : 0;
      // A stereo right camera feeds its left's plugins.
      if (stereo_left_of_right_.count(sensor) && kinds.count(stereo_left_of_right_[sensor]))
        k |= kinds[stereo_left_of_right_[sensor]];
      if (k == 0) {
        log(opt_.log_prefix + ": topic " + name + " (sensor '" + sensor +
            "') feeds no enabled plugin: not subscribed");
        continue;
      }
      t->accepted = kindsFor(k);
    }
    t->expected = typeWords(t->accepted);
    if (t->is_imu) {
      imu_topic_ = t.get();
      topics_.push_back(std::move(t));
    } else {
      others.push_back(std::move(t));
    }
  }
  if (!imu_topic_)
    throw std::runtime_error("no topic feeds the IMU sensor '" + d_.imu.sensor + "'");
  for (auto& t : others) topics_.push_back(std::move(t));
}

void LiveCore::start() {
  rt::Options o;
  o.mode = opt_.mode;
  o.rate = opt_.wait_for_plugins ? 0.0 : 1.0;
  o.verbose = opt_.verbose;
  o.log = [this](const std::string& line) { log(line); };
  // The IMU-rate trajectory streams into the output set's partial directory from the start
  // (memory stays flat); writeOutputs() at shutdown publishes the whole set together.
  o.write_outputs = !opt_.no_output;
  o.output_directory = opt_.out_dir;
  pipeline_ = rt::Pipeline::fromFile(opt_.config, o);
  if (ros_.publish_static_tf) publishStaticTf();
  pipeline_->onImuState([this](const rt::ImuState& s) { publishState(s); });
  pipeline_->onKeyframe([this](const rt::Keyframe& k) { onKeyframe(k); });
  pipeline_->onHealth([this](const rt::HealthEvent& e) {
    {
      std::lock_guard<std::mutex> lk(stats_mu_);
      latest_health_[e.module] = e;
    }
    diagnostics_due_ = true;
  });
  pipeline_->onProduct([this](const rt::Product& p) { onProduct(p); });
  pipeline_->start();
  worker_ = std::thread([this] { inputWorker(); });
}

bool LiveCore::checkType(LiveTopic& t, const std::string& type, const std::string& publisher) {
  if (t.accepted.empty()) return true;
  for (MsgKind k : t.accepted)
    if (tx_.typeName(k) == type) return true;
  ++t.wrong_type;
  reportWrongType(t, type, publisher);
  return false;
}

void LiveCore::reportWrongType(LiveTopic& t, const std::string& type,
                               const std::string& publisher) {
  bool first = false;
  {
    std::lock_guard<std::mutex> lk(t.mu);
    first = t.reported_types.insert(type).second;
  }
  if (!first) return;
  const std::string reason = "topic " + t.name + " has type " + type + ", expected " + t.expected +
                             " (sensor '" + t.sensor + "', published by " + publisher +
                             "); its messages are ignored";
  log(opt_.log_prefix + ": error: " + reason);
  event(newest_imu_t_.load(), "source/" + t.sensor, "failed", reason);
}

void LiveCore::onMalformed(LiveTopic* t, const std::string& why) {
  ++t->malformed;
  log(opt_.log_prefix + ": message on " + t->name + " skipped: " + why);
}

void LiveCore::onClock(int64_t t) {
  bool jumped = false;
  int64_t before = 0;
  {
    std::lock_guard<std::mutex> lk(clock_mu_);
    before = clock_jump_.newest();
    jumped = clock_jump_.jumpedBack(t);
  }
  if (jumped)
    resetPipeline("/clock jumped back from " + fmt(seconds(before)) + " s to " + fmt(seconds(t)) +
                      " s (a bag restarted?)",
                  t);
}

void LiveCore::resetPipeline(const std::string& reason, int64_t new_t) {
  std::unique_lock<std::shared_mutex> lk(push_mu_);
  const size_t dropped = input_.clear();
  try {
    pipeline_->reset(reason);
  } catch (const std::exception& e) {
    log(opt_.log_prefix + ": error: reset failed: " + e.what());
  }
  {
    std::lock_guard<std::mutex> ik(imu_mu_);
    imu_gate_.reset();
  }
  {
    std::lock_guard<std::mutex> ck(clock_mu_);
    clock_jump_.restartAt(new_t);
  }
  for (auto& t : topics_) {
    std::lock_guard<std::mutex> tk(t->mu);
    t->stale.reset();
  }
  stereo_pending_.clear();
  imu_stale_ = false;
  newest_imu_t_ = 0;
  {
    std::lock_guard<std::mutex> sk(stats_mu_);
    ++resets_;
  }
  {
    std::lock_guard<std::mutex> pk(path_mu_);
    path_.clear();
  }
  lk.unlock();
  event(new_t, "source", "degraded",
        "pipeline reset: " + reason + "; " + std::to_string(dropped) +
            " queued measurement(s) of the previous run dropped");
}

void LiveCore::onImuMessage(LiveTopic* t, const sensor_msgs::Imu& msg, int64_t arrival,
                            int64_t callback) {
  Measurement m;
  m.sensor = t->sensor;
  std::string why;
  if (!rosmsg::fromImu(msg, m, why)) {
    ++t->malformed;
    log(opt_.log_prefix + ": IMU message on " + t->name + " skipped: " + why);
    return;
  }
  ImuOrderGate::Verdict verdict;
  int64_t last = 0;
  {
    std::lock_guard<std::mutex> lk(imu_mu_);
    last = imu_gate_.last();
    verdict = imu_gate_.check(m.t);
    imu_duplicates_ = imu_gate_.duplicates();
    imu_out_of_order_ = imu_gate_.outOfOrder();
  }
  if (verdict == ImuOrderGate::Verdict::kDuplicate || verdict == ImuOrderGate::Verdict::kOutOfOrder)
    return;  // counted
  if (verdict == ImuOrderGate::Verdict::kJumpBack) {
    resetPipeline("IMU stamps jumped back from " + fmt(seconds(last)) + " s to " +
                      fmt(seconds(m.t)) + " s (the stream restarted)",
                  m.t);
    std::lock_guard<std::mutex> lk(imu_mu_);
    imu_gate_.check(m.t);
  }
  const int64_t prev = newest_imu_t_.exchange(m.t);
  if (prev > 0 && m.t > prev) imu_period_ns_ = m.t - prev;
  if (imu_stale_.exchange(false))
    event(m.t + imu_offset_ns_, "source/" + t->sensor, "ok", "IMU messages again on " + t->name);
  {
    std::shared_lock<std::shared_mutex> lk(push_mu_);
    t_imu_arrival_ns = arrival;
    t_imu_callback_ns = callback;
    pipeline_->pushImu(t->sensor, m.t, m.imu.gyro, m.imu.acc);
    t_imu_arrival_ns = 0;
    t_imu_callback_ns = 0;
  }
  ++t->pushed;
}

void LiveCore::onInputMessage(LiveTopic* t, std::shared_ptr<const LivePayload> payload) {
  input_.push({t, std::move(payload)});
}

void LiveCore::inputWorker() {
  Queued q;
  while (input_.pop(&q)) {
    try {
      pushInput(*q.topic, *q.payload);
    } catch (const std::exception& e) {
      ++q.topic->malformed;
      log(opt_.log_prefix + ": message on " + q.topic->name + " skipped: " + e.what());
    }
    q.payload.reset();
    input_.done();
  }
}

void LiveCore::pushInput(LiveTopic& t, const LivePayload& payload) {
  Measurement m;
  m.sensor = t.sensor;
  std::string why;
  if (!payload.toMeasurement(m, why)) {
    ++t.malformed;
    log(opt_.log_prefix + ": message on " + t.name + " (" + payload.typeName() +
        ") skipped: " + why);
    return;
  }
  bool recovered = false;
  {
    std::lock_guard<std::mutex> lk(t.mu);
    recovered = t.stale.message(m.t + t.offset_ns);
  }
  if (recovered)
    event(m.t + t.offset_ns, "source/" + t.sensor, "ok", "messages again on " + t.name);
  pushMeasurement(m);
  ++t.pushed;
}

void LiveCore::pushMeasurement(Measurement& m) {
  std::shared_lock<std::shared_mutex> lk(push_mu_);
  // Stereo: the right view waits for its left within 1 ms (as the bag source pairs them) and
  // both go in as one measurement of the left camera.
  if (m.kind == SOD_MEAS_IMAGE && !d_.source.stereo_pairs.empty()) {
    const bool is_right = stereo_left_of_right_.count(m.sensor) > 0;
    const bool is_left = d_.source.stereo_pairs.count(m.sensor) > 0;
    if (is_left || is_right) {
      const std::string left = is_right ? stereo_left_of_right_.at(m.sensor) : m.sensor;
      const std::string right = is_right ? m.sensor : d_.source.stereo_pairs.at(m.sensor);
      const std::string other = is_right ? left : right;
      auto it = stereo_pending_.find(other);
      if (it != stereo_pending_.end() && std::llabs(it->second->t - m.t) <= 1000000) {
        Measurement merged = is_right ? *it->second : m;
        const Measurement& r = is_right ? m : *it->second;
        merged.sensor = left;
        merged.images.push_back(r.images.front());
        stereo_pending_.erase(it);
        MeasurementView v(merged);
        pipeline_->push(*v.get());
        return;
      }
      if (stereo_pending_.count(m.sensor)) ++stereo_unpaired_;
      stereo_pending_[m.sensor] = std::make_shared<Measurement>(std::move(m));
      return;
    }
  }
  MeasurementView v(m);
  pipeline_->push(*v.get());
}

// ------------------------------------------------------------------ outputs
void LiveCore::publishState(const rt::ImuState& s) {
  nav_msgs::Odometry o;
  o.header.stamp = rosTime(s.t - imu_offset_ns_);
  o.header.frame_id = ros_.odom_frame;
  o.child_frame_id = ros_.body_frame;
  o.pose.pose.position.x = s.p_W[0];
  o.pose.pose.position.y = s.p_W[1];
  o.pose.pose.position.z = s.p_W[2];
  o.pose.pose.orientation.x = s.q_WB[0];
  o.pose.pose.orientation.y = s.q_WB[1];
  o.pose.pose.orientation.z = s.q_WB[2];
  o.pose.pose.orientation.w = s.q_WB[3];
  // ROS's odometry twist is in the child frame (B): v_B = R_WB^T v_W.
  const Eigen::Quaterniond q(s.q_WB[3], s.q_WB[0], s.q_WB[1], s.q_WB[2]);
  const Eigen::Vector3d v_B =
      q.normalized().conjugate() * Eigen::Vector3d(s.v_W[0], s.v_W[1], s.v_W[2]);
  o.twist.twist.linear.x = v_B.x();
  o.twist.twist.linear.y = v_B.y();
  o.twist.twist.linear.z = v_B.z();
  o.twist.twist.angular.x = s.omega_B[0];
  o.twist.twist.angular.y = s.omega_B[1];
  o.twist.twist.angular.z = s.omega_B[2];
  ros1::poseCovarianceToRos(s.covariance, s.q_WB, o.pose.covariance.data());
  // Gyro white-noise variance of one sample, sigma_g^2 / dt, needs the IMU period; until it is
  // measured the angular twist covariance holds the bias part only.
  const double dt = imu_period_ns_ > 0 ? seconds(imu_period_ns_) : 0.0;
  const double sg = d_.imu.noise.gyro_noise_density;
  ros1::twistCovarianceToRos(s.covariance, s.q_WB, s.v_W, dt > 0 ? sg * sg / dt : 0.0,
                             o.twist.covariance.data());
  tx_.publishOdometry(o);
  if (ros_.publish_tf) {
    geometry_msgs::TransformStamped tf;
    tf.header = o.header;
    tf.child_frame_id = o.child_frame_id;
    tf.transform.translation.x = s.p_W[0];
    tf.transform.translation.y = s.p_W[1];
    tf.transform.translation.z = s.p_W[2];
    tf.transform.rotation = o.pose.pose.orientation;
    tx_.publishTf(tf);
  }
  const int64_t arrival = t_imu_arrival_ns > 0 ? t_imu_arrival_ns : s.arrival_steady_ns;
  const int64_t now = steadyNs();
  std::lock_guard<std::mutex> lk(imu_stats_mu_);
  ++odometry_published_;
  if (arrival > 0) latency_.add(now - arrival);
  if (t_imu_callback_ns > 0) processing_.add(now - t_imu_callback_ns);
}

void LiveCore::onKeyframe(const rt::Keyframe& k) {
  geometry_msgs::PoseStamped p;
  p.header.stamp = rosTime(k.state.t - imu_offset_ns_);
  p.header.frame_id = ros_.odom_frame;
  p.pose.position.x = k.state.p_W[0];
  p.pose.position.y = k.state.p_W[1];
  p.pose.position.z = k.state.p_W[2];
  p.pose.orientation.x = k.state.q_WB[0];
  p.pose.orientation.y = k.state.q_WB[1];
  p.pose.orientation.z = k.state.q_WB[2];
  p.pose.orientation.w = k.state.q_WB[3];
  nav_msgs::Path path;
  ++keyframes_;
  {
    std::lock_guard<std::mutex> lk(path_mu_);
    path_.push_back(p);
    while (path_.size() > ros_.path_max_poses) path_.pop_front();
    // The whole path goes out at most twice a second: it grows with the run.
    const int64_t now = steadyNs();
    if (now - last_path_publish_ns_ < 500000000) return;
    last_path_publish_ns_ = now;
    path.header = p.header;
    path.poses.assign(path_.begin(), path_.end());
  }
  tx_.publishPath(path);
}

std::string LiveCore::frameOf(const std::string& frame) const {
  if (frame == "W" || frame.empty()) return ros_.odom_frame;
  if (frame == "B") return ros_.body_frame;
  const auto it = ros_.sensor_frames.find(frame);
  return it != ros_.sensor_frames.end() ? it->second : frame;
}

void LiveCore::onProduct(const rt::Product& p) {
  const std::string topic = ros_.product_prefix + "/" + p.plugin + "/" + p.name;
  if (!tx_.productWanted(topic)) return;  // nobody listens: spare the conversion
  const size_t n = p.xyz.size() / 3;
  const bool has_i = p.intensity.size() == n && n > 0;
  sensor_msgs::PointCloud2 c;
  c.header.stamp = rosTime(p.t - imu_offset_ns_);
  c.header.frame_id = frameOf(p.frame);
  sensor_msgs::PointCloud2Modifier mod(c);
  if (has_i) {
    mod.setPointCloud2Fields(
        4, "x", 1, sensor_msgs::PointField::FLOAT32, "y", 1, sensor_msgs::PointField::FLOAT32, "z",
        1, sensor_msgs::PointField::FLOAT32, "intensity", 1, sensor_msgs::PointField::FLOAT32);
  } else {
    mod.setPointCloud2FieldsByString(1, "xyz");
  }
  mod.resize(n);
  float* dst = reinterpret_cast<float*>(c.data.data());
  const size_t stride = c.point_step / sizeof(float);
  for (size_t i = 0; i < n; ++i) {
    dst[i * stride + 0] = p.xyz[3 * i + 0];
    dst[i * stride + 1] = p.xyz[3 * i + 1];
    dst[i * stride + 2] = p.xyz[3 * i + 2];
    if (has_i) dst[i * stride + 3] = p.intensity[i];
  }
  tx_.publishProduct(topic, c);
  ++products_published_;
}

void LiveCore::publishStaticTf() {
  std::vector<geometry_msgs::TransformStamped> tfs;
  const ros::Time now = rosTime(tx_.nowNs());
  for (const auto& [name, s] : d_.sensors) {
    geometry_msgs::TransformStamped tf;
    tf.header.stamp = now;
    tf.header.frame_id = ros_.body_frame;
    tf.child_frame_id = frameOf(name);
    tf.transform.translation.x = s.T_B_S.translation.x();
    tf.transform.translation.y = s.T_B_S.translation.y();
    tf.transform.translation.z = s.T_B_S.translation.z();
    const Eigen::Quaterniond q = s.T_B_S.rotation.normalized();
    tf.transform.rotation.x = q.x();
    tf.transform.rotation.y = q.y();
    tf.transform.rotation.z = q.z();
    tf.transform.rotation.w = q.w();
    tfs.push_back(tf);
  }
  if (!tfs.empty()) tx_.publishStaticTf(tfs);
}

void LiveCore::checkStaleness() {
  const int64_t imu_t = newest_imu_t_.load();
  if (imu_t > 0) {
    for (auto& t : topics_) {
      if (t->is_imu) continue;
      bool became = false;
      int64_t last = 0;
      {
        std::lock_guard<std::mutex> lk(t->mu);
        became = t->stale.imuAt(imu_t + imu_offset_ns_);
        last = t->stale.last();
      }
      if (became)
        event(imu_t + imu_offset_ns_, "source/" + t->sensor, "degraded",
              "no message on " + t->name + " for " +
                  fmt(seconds(imu_t + imu_offset_ns_ - last), 2) +
                  " s of IMU time (stale_timeout_s " + fmt(ros_.stale_timeout_s, 2) +
                  "); the estimator continues on the IMU and the other sensors");
    }
  }
  // The IMU itself, on the steady clock while the node's clock runs (a paused bag is no
  // fault): the newest arrival at the process, so an IMU thread that is behind is not taken for
  // a silent IMU.
  const int64_t last = newest_imu_arrival_.load();
  const int64_t now_clock = tx_.nowNs();
  const bool clock_moves = now_clock != last_clock_check_;
  last_clock_check_ = now_clock;
  if (last > 0 && clock_moves && !imu_stale_ && steadyNs() - last > imu_stale_ns_) {
    imu_stale_ = true;
    event(imu_t + imu_offset_ns_, "source/" + d_.imu.sensor, "failed",
          "no IMU message on " + imu_topic_->name + " for more than " +
              fmt(ros_.stale_timeout_s, 2) + " s: no odometry is published until it returns");
  }
}

void LiveCore::tick() {
  checkStaleness();
  const int64_t now = steadyNs();
  const int64_t period = static_cast<int64_t>(ros_.diagnostics_period_s * 1e9);
  if (now - last_diag_ns_ >= period || (diagnostics_due_ && now - last_diag_ns_ >= 100000000)) {
    diagnostics_due_ = false;
    last_diag_ns_ = now;
    publishDiagnostics();
  }
}

void LiveCore::publishDiagnostics() {
  diagnostic_msgs::DiagnosticArray a;
  a.header.stamp = rosTime(tx_.nowNs());
  auto kv = [](diagnostic_msgs::DiagnosticStatus& s, const std::string& k, const std::string& v) {
    diagnostic_msgs::KeyValue x;
    x.key = k;
    x.value = v;
    s.values.push_back(x);
  };
  auto level = [](const std::string& state) {
    return state == "ok"         ? diagnostic_msgs::DiagnosticStatus::OK
           : state == "degraded" ? diagnostic_msgs::DiagnosticStatus::WARN
                                 : diagnostic_msgs::DiagnosticStatus::ERROR;
  };
  const std::string hw = d_.name.empty() ? "superodom" : d_.name;
  // The pipeline is asked before stats_mu_ is taken: its callbacks take stats_mu_ while the
  // pipeline may hold its own lock.
  const bool init = pipeline_->initialized();
  const std::vector<rt::FactorCounts> counts = pipeline_->factorCounts();
  std::map<std::string, rt::HealthEvent> health;
  {
    std::lock_guard<std::mutex> lk(stats_mu_);
    health = latest_health_;
    diagnostic_msgs::DiagnosticStatus s;
    s.name = "superodom: odometry";
    s.hardware_id = hw;
    s.level = imu_stale_ ? diagnostic_msgs::DiagnosticStatus::ERROR
              : init     ? diagnostic_msgs::DiagnosticStatus::OK
                         : diagnostic_msgs::DiagnosticStatus::WARN;
    s.message = imu_stale_ ? "no IMU" : init ? "running" : "waiting for initialisation";
    kv(s, "imu_received", std::to_string(imu_topic_->received.load()));
    kv(s, "imu_dropped_duplicate", std::to_string(imu_duplicates_.load()));
    kv(s, "imu_dropped_out_of_order", std::to_string(imu_out_of_order_.load()));
    kv(s, "keyframes", std::to_string(keyframes_));
    kv(s, "resets", std::to_string(resets_));
    {
      std::lock_guard<std::mutex> ik(imu_stats_mu_);
      kv(s, "odometry_published", std::to_string(odometry_published_));
      kv(s, "latency_median_ms", fmt(latency_.quantileMs(0.5), 4));
      kv(s, "latency_p99_ms", fmt(latency_.quantileMs(0.99), 4));
    }
    a.status.push_back(s);
  }
  for (auto& t : topics_) {
    diagnostic_msgs::DiagnosticStatus s;
    s.name = "superodom: input " + t->sensor;
    s.hardware_id = hw;
    const auto h = health.find("source/" + t->sensor);
    s.level = h != health.end() ? level(h->second.state) : diagnostic_msgs::DiagnosticStatus::OK;
    s.message =
        h != health.end() ? h->second.reason : (t->received ? "receiving" : "no message yet");
    kv(s, "topic", t->name);
    kv(s, "received", std::to_string(t->received.load()));
    kv(s, "pushed", std::to_string(t->pushed.load()));
    kv(s, "dropped_queue_full", std::to_string(t->dropped_queue.load()));
    kv(s, "dropped_on_reset", std::to_string(t->dropped_reset.load()));
    kv(s, "wrong_type", std::to_string(t->wrong_type.load()));
    kv(s, "malformed", std::to_string(t->malformed.load()));
    a.status.push_back(s);
  }
  for (const auto& c : counts) {
    diagnostic_msgs::DiagnosticStatus s;
    s.name = "superodom: plugin " + c.plugin;
    s.hardware_id = hw;
    const auto h = health.find(c.plugin);
    s.level = h != health.end() ? level(h->second.state) : diagnostic_msgs::DiagnosticStatus::OK;
    s.message = h != health.end() ? h->second.reason : "ok";
    kv(s, "factors_submitted", std::to_string(c.submitted));
    kv(s, "factors_accepted", std::to_string(c.accepted));
    kv(s, "factors_rejected", std::to_string(c.rejected));
    for (const auto& [why, n] : c.rejected_by_reason) kv(s, "rejected_" + why, std::to_string(n));
    a.status.push_back(s);
    health.erase(c.plugin);
  }
  // Any other module that reported (the estimator, the source).
  for (const auto& [module, e] : health) {
    if (module.rfind("source/", 0) == 0) continue;
    diagnostic_msgs::DiagnosticStatus s;
    s.name = "superodom: " + module;
    s.hardware_id = hw;
    s.level = level(e.state);
    s.message = e.reason;
    a.status.push_back(s);
  }
  tx_.publishDiagnostics(a);
}

std::string LiveCore::liveReport() {
  json live;
  std::lock_guard<std::mutex> lk(stats_mu_);
  {
    std::lock_guard<std::mutex> ik(imu_stats_mu_);
    live["latency_ms"] = {
        {"from", opt_.arrival_from},        {"to", "return of the odometry (and TF) publish"},
        {"samples", latency_.count()},      {"median", latency_.quantileMs(0.5)},
        {"p99", latency_.quantileMs(0.99)}, {"max", latency_.maxMs()},
        {"mean", latency_.meanMs()}};
    // The part of it spent in the IMU callback (the rest is the wait for the IMU thread).
    live["imu_callback_ms"] = {
        {"from", "entry of the IMU callback"}, {"to", "return of the odometry (and TF) publish"},
        {"samples", processing_.count()},      {"median", processing_.quantileMs(0.5)},
        {"p99", processing_.quantileMs(0.99)}, {"max", processing_.maxMs()},
        {"mean", processing_.meanMs()}};
    live["odometry_published"] = odometry_published_;
  }
  live["keyframes_published"] = keyframes_.load();
  live["products_published"] = products_published_.load();
  live["resets"] = resets_;
  live["imu"] = {{"topic", imu_topic_->name},
                 {"received", imu_topic_->received.load()},
                 {"pushed", imu_topic_->pushed.load()},
                 {"dropped_queue_full", imu_topic_->dropped_queue.load()},
                 {"dropped_duplicate", imu_duplicates_.load()},
                 {"dropped_out_of_order", imu_out_of_order_.load()},
                 {"wrong_type", imu_topic_->wrong_type.load()},
                 {"malformed", imu_topic_->malformed.load()}};
  json inputs = json::object();
  for (const auto& t : topics_) {
    if (t->is_imu) continue;
    inputs[t->sensor] = {{"topic", t->name},
                         {"received", t->received.load()},
                         {"pushed", t->pushed.load()},
                         {"dropped_queue_full", t->dropped_queue.load()},
                         {"dropped_on_reset", t->dropped_reset.load()},
                         {"wrong_type", t->wrong_type.load()},
                         {"malformed", t->malformed.load()}};
  }
  live["inputs"] = inputs;
  live["stereo_unpaired"] = stereo_unpaired_;
  json ev = json::array();
  for (const auto& e : events_)
    ev.push_back(
        {{"t", seconds(e.t)}, {"module", e.module}, {"state", e.state}, {"reason", e.reason}});
  live["events"] = ev;
  live["events_not_kept"] = events_dropped_;
  live["use_sim_time"] = ros_.use_sim_time;
  live["mode"] = opt_.mode;
  return json{{"live", live}}.dump();
}

void LiveCore::finish(const std::string& why) {
  log(opt_.log_prefix + ": " + why + ": stopping the subscribers, flushing the window");
  input_.drain();
  input_.close();
  if (worker_.joinable()) worker_.join();
  pipeline_->finish();
  publishDiagnostics();
  if (!opt_.no_output) {
    pipeline_->writeOutputs(liveReport());
    out_ << opt_.log_prefix << ": outputs written to "
         << (opt_.out_dir.empty() ? pipeline_->outputDirectory() : opt_.out_dir) << "\n";
  }
  std::lock_guard<std::mutex> lk(stats_mu_);
  std::lock_guard<std::mutex> ik(imu_stats_mu_);
  out_ << opt_.log_prefix << ": " << imu_topic_->received.load() << " IMU messages ("
       << imu_duplicates_.load() << " duplicate, " << imu_out_of_order_.load()
       << " out of order dropped), " << odometry_published_ << " odometry published, " << keyframes_
       << " keyframes, " << resets_ << " reset(s); latency median "
       << fmt(latency_.quantileMs(0.5), 3) << " ms, p99 " << fmt(latency_.quantileMs(0.99), 3)
       << " ms\n";
}

}  // namespace superodom::live
