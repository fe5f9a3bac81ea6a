// The live ROS 1 node. Threads (docs/architecture.md, "Live node"):
//  - IMU thread: its own callback queue with the IMU and /clock subscriptions. An IMU message is
//    checked (type, order), pushed into the pipeline, and the pipeline's IMU-rate state comes
//    back synchronously on this thread and is published (Odometry, TF) before the callback
//    returns; the latency is measured from the message's arrival (stamped by the IMU callback
//    queue as roscpp hands it over) to the return of publish().
//  - input thread: a second callback queue for every other topic; its callbacks only move the
//    message into a bounded per-sensor queue (full: the oldest is dropped and counted), so that
//    roscpp's own subscription queues never overflow silently.
//  - input worker: converts queued messages (point clouds, images, ...) into measurements and
//    pushes them into the pipeline.
//  - main thread: signals, diagnostics, staleness, and at the end finish() + writeOutputs().
//  - the pipeline's own threads (one worker per plugin in real-time mode, and the core thread
//    that steps behind the IMU and solves); products arrive on the workers, keyframes and health
//    events on the core thread, and are published from there (roscpp publishers are
//    thread-safe).
#include "core/ros1/ros_node.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Path.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <rosgraph_msgs/Clock.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <signal.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>
#include <topic_tools/shape_shifter.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <iomanip>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <ostream>
#include <set>
#include <shared_mutex>
#include <sstream>
#include <superodom/runtime.hpp>
#include <thread>

#include "core/config/deployment.h"
#include "core/host/plugin_host.h"
#include "core/io/measurement.h"
#include "core/io/ros_message_convert.h"
#include "core/ros1/live_input.h"
#include "core/ros1/ros_covariance.h"

namespace superodom::ros1 {
namespace {

using Clock = std::chrono::steady_clock;
using ShapeShifter = topic_tools::ShapeShifter;
using json = nlohmann::json;
namespace rt = superodom::runtime;

const std::string kImuType = "sensor_msgs/Imu";
const std::string kCloudType = "sensor_msgs/PointCloud2";
const std::string kImageType = "sensor_msgs/Image";
const std::string kFixType = "sensor_msgs/NavSatFix";
const std::string kOdomType = "nav_msgs/Odometry";
const std::string kTwistType = "geometry_msgs/TwistStamped";

// Arrival and callback entry of the IMU sample being pushed on this thread (0: none), for the
// latency.
thread_local int64_t t_imu_arrival_ns = 0;
thread_local int64_t t_imu_callback_ns = 0;

int64_t steadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// ------------------------------------------------------------------ signals
std::atomic<int> g_signal{0};
void onSignal(int sig) {
  if (g_signal.exchange(sig) != 0) {
    // A second signal while flushing: stop at once. The unpublished outputs go (a set being
    // published is completed by the next run); the previous outputs stay as they were.
    rt::discardUnpublishedOutputs();
    signal(sig, SIG_DFL);
    raise(sig);
  }
}

// ------------------------------------------------------------------ IMU arrival stamps
// The IMU subscription's callback queue. roscpp calls addCallback() on its network thread as
// soon as a message has been read from the socket, so the steady-clock time taken there is the
// message's arrival at this process; the IMU callback pops it (one per message, in order: the
// queue serves the IMU subscription only, and its depth is such that roscpp never drops).
class ArrivalStampingQueue : public ros::CallbackQueueInterface {
 public:
  void addCallback(const ros::CallbackInterfacePtr& callback, uint64_t owner_id) override {
    const int64_t now = steadyNs();
    newest_ = now;
    {
      std::lock_guard<std::mutex> lk(mu_);
      arrivals_.push_back(now);
    }
    queue_.addCallback(callback, owner_id);
  }
  void removeByID(uint64_t owner_id) override { queue_.removeByID(owner_id); }
  int64_t popArrival() {
    std::lock_guard<std::mutex> lk(mu_);
    if (arrivals_.empty()) return steadyNs();
    const int64_t t = arrivals_.front();
    arrivals_.pop_front();
    return t;
  }
  ros::CallbackQueue* queue() { return &queue_; }
  // Arrival of the newest message, whether or not the IMU thread has got to it yet.
  int64_t newestArrival() const { return newest_; }

 private:
  std::atomic<int64_t> newest_{0};
  ros::CallbackQueue queue_;
  std::mutex mu_;
  std::deque<int64_t> arrivals_;
};

// ------------------------------------------------------------------ per-topic bookkeeping
struct Topic {
  std::string name;                         // the ROS topic
  std::string sensor;                       // the deployment's sensor name
  std::vector<std::string> accepted_types;  // empty: any (generic payload)
  std::string expected;                     // words for messages ("sensor_msgs/Imu")
  bool is_imu = false;
  int64_t offset_ns = 0;  // the sensor's deployment time offset (for staleness in host time)
  // Counters (atomic: read by the main thread for diagnostics).
  std::atomic<uint64_t> received{0}, pushed{0}, dropped_queue{0}, wrong_type{0}, malformed{0},
      dropped_reset{0};
  std::mutex mu;                         // guards the two below
  std::set<std::string> reported_types;  // wrong types already reported (one error each)
  StaleTracker stale{0};
  ros::Subscriber sub;
};

struct Queued {
  Topic* topic;
  boost::shared_ptr<const ShapeShifter> msg;
};

// Bounded FIFO of the non-IMU messages, at most `cap` per sensor (the oldest of that sensor is
// dropped when a new one arrives at a full queue).
class InputQueue {
 public:
  explicit InputQueue(size_t cap) : cap_(cap) {}
  void push(Queued q) {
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
  // Blocks until an item or close(); false when closed and empty.
  bool pop(Queued* out) {
    std::unique_lock<std::mutex> lk(mu_);
    cv_.wait(lk, [&] { return closed_ || !items_.empty(); });
    if (items_.empty()) return false;
    *out = std::move(items_.front());
    items_.pop_front();
    --per_topic_[out->topic];
    ++busy_;
    return true;
  }
  void done() {
    std::lock_guard<std::mutex> lk(mu_);
    --busy_;
    idle_cv_.notify_all();
  }
  // Drops everything queued (counted per topic); returns how many.
  size_t clear() {
    std::lock_guard<std::mutex> lk(mu_);
    const size_t n = items_.size();
    for (auto& q : items_) ++q.topic->dropped_reset;
    items_.clear();
    per_topic_.clear();
    return n;
  }
  // Waits until everything queued has been pushed (for the flush at shutdown).
  void drain() {
    std::unique_lock<std::mutex> lk(mu_);
    idle_cv_.wait(lk, [&] { return items_.empty() && busy_ == 0; });
  }
  void close() {
    {
      std::lock_guard<std::mutex> lk(mu_);
      closed_ = true;
    }
    cv_.notify_all();
  }

 private:
  size_t cap_;
  std::mutex mu_;
  std::condition_variable cv_, idle_cv_;
  std::deque<Queued> items_;
  std::map<Topic*, size_t> per_topic_;
  int busy_ = 0;
  bool closed_ = false;
};

// ------------------------------------------------------------------ what each sensor takes
// The ROS types a sensor may carry follow from the measurement kinds its plugins consume
// (their descriptors), so that a topic of the wrong type is refused by name instead of being
// passed on as a generic payload no plugin reads.
void typesForKinds(uint32_t kinds, Topic& topic) {
  if (kinds & SOD_MEAS_GENERIC) return;  // any type: serialised payload
  if (kinds & SOD_MEAS_IMU) topic.accepted_types.push_back(kImuType);
  if (kinds & SOD_MEAS_POINT_CLOUD) topic.accepted_types.push_back(kCloudType);
  if (kinds & SOD_MEAS_IMAGE) topic.accepted_types.push_back(kImageType);
  if (kinds & SOD_MEAS_WHEEL) {
    topic.accepted_types.push_back(kOdomType);
    topic.accepted_types.push_back(kTwistType);
  }
  if (kinds & SOD_MEAS_GNSS) topic.accepted_types.push_back(kFixType);
  for (size_t i = 0; i < topic.accepted_types.size(); ++i)
    topic.expected += (i ? " or " : "") + topic.accepted_types[i];
}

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

// ------------------------------------------------------------------ the node
class LiveNode {
 public:
  LiveNode(const RosNodeOptions& opt, const Deployment& d, std::ostream& out, std::ostream& err)
      : opt_(opt),
        d_(d),
        ros_(d.source.ros),
        out_(out),
        err_(err),
        imu_gate_(static_cast<int64_t>(ros_.clock_jump_back_s * 1e9)),
        clock_jump_(static_cast<int64_t>(ros_.clock_jump_back_s * 1e9)),
        imu_stale_ns_(static_cast<int64_t>(ros_.stale_timeout_s * 1e9)),
        input_(ros_.queue_size) {
    imu_offset_ns_ = static_cast<int64_t>(std::llround(d.imu.time_offset_s * 1e9));
    // Gyro white-noise variance of one sample needs the IMU period; until it is measured the
    // angular twist covariance holds the bias part only.
  }

  int run();

 private:
  void log(const std::string& line) {
    std::lock_guard<std::mutex> lk(log_mu_);
    err_ << line << "\n" << std::flush;
  }
  void event(int64_t t, const std::string& module, const std::string& state,
             const std::string& reason);

  void buildTopics();
  void subscribe(ros::NodeHandle& nh);
  bool checkType(Topic& topic, const ros::MessageEvent<const ShapeShifter>& ev);
  void onImuMessage(Topic* topic, const ros::MessageEvent<const ShapeShifter>& ev);
  void onInputMessage(Topic* topic, const ros::MessageEvent<const ShapeShifter>& ev);
  void onClock(const rosgraph_msgs::Clock::ConstPtr& msg);
  void inputWorker();
  void pushInput(const Queued& q);
  void pushMeasurement(Measurement& m);
  void resetPipeline(const std::string& reason, int64_t new_t);

  void publishState(const rt::ImuState& s);
  void onKeyframe(const rt::Keyframe& k);
  void onProduct(const rt::Product& p);
  void publishStaticTf();
  void publishDiagnostics();
  void checkStaleness();
  std::string frameOf(const std::string& frame) const;
  std::string liveReport();

  const RosNodeOptions& opt_;
  const Deployment& d_;
  const RosSourceConfig& ros_;
  std::ostream& out_;
  std::ostream& err_;
  std::mutex log_mu_;

  std::unique_ptr<rt::Pipeline> pipeline_;
  // Pushes hold it shared, reset() exclusively: a reset never interleaves with a push.
  std::shared_mutex push_mu_;

  std::vector<std::unique_ptr<Topic>> topics_;
  Topic* imu_topic_ = nullptr;
  std::map<std::string, std::string> stereo_left_of_right_;  // right sensor -> left sensor
  std::map<std::string, std::shared_ptr<Measurement>> stereo_pending_;  // by sensor
  uint64_t stereo_unpaired_ = 0;

  ArrivalStampingQueue imu_queue_;
  ros::CallbackQueue input_queue_;
  std::unique_ptr<ros::AsyncSpinner> imu_spinner_, input_spinner_;
  ros::Subscriber clock_sub_;
  ros::Publisher odom_pub_, path_pub_, diag_pub_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> tf_;
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> static_tf_;
  std::mutex product_mu_;
  std::map<std::string, ros::Publisher> product_pubs_;
  std::atomic<uint64_t> products_published_{0};

  std::mutex imu_mu_;  // guards imu_gate_ (IMU thread; reset from the /clock callback)
  ImuOrderGate imu_gate_;
  ClockJumpDetector clock_jump_;
  std::mutex clock_mu_;  // guards clock_jump_ (/clock callback, reset)
  int64_t imu_offset_ns_ = 0;
  int64_t imu_period_ns_ = 0;  // median-free running estimate: the newest accepted interval
  std::atomic<int64_t> newest_imu_t_{0};
  std::atomic<bool> imu_stale_{false};
  int64_t imu_stale_ns_;
  std::atomic<uint64_t> imu_duplicates_{0}, imu_out_of_order_{0};  // copies of the gate's
  ros::Time last_ros_check_;

  InputQueue input_;
  std::thread worker_;

  // Outputs and statistics. The IMU thread takes only imu_stats_mu_ (after stats_mu_ where both
  // are held), and only for the counters: nothing it waits for is held long.
  std::mutex stats_mu_;
  std::mutex imu_stats_mu_;
  LatencyHistogram latency_;     // arrival -> odometry published
  LatencyHistogram processing_;  // IMU callback entry -> odometry published
  uint64_t odometry_published_ = 0;
  std::atomic<uint64_t> keyframes_{0};
  uint64_t resets_ = 0;
  std::mutex path_mu_;  // the path is copied for each publication: not under stats_mu_
  std::deque<geometry_msgs::PoseStamped> path_;
  Clock::time_point last_path_publish_{};
  std::vector<rt::HealthEvent> events_;  // the node's own and the pipeline's, capped
  uint64_t events_dropped_ = 0;
  std::map<std::string, rt::HealthEvent> latest_health_;  // by module
  std::atomic<bool> diagnostics_due_{false};
};

void LiveNode::event(int64_t t, const std::string& module, const std::string& state,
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
  log("superodom ros: " + module + " " + state + ": " + reason);
}

void LiveNode::buildTopics() {
  // The kinds each sensor's plugins consume, from their descriptors.
  std::map<std::string, uint32_t> kinds;
  for (const auto& p : d_.plugins) {
    if (!p.enabled) continue;
    auto lib = PluginLibrary::load(resolvePlugin(p.library, d_.plugin_paths));
    for (const auto& in : p.inputs) kinds[in] |= lib->descriptor().consumes;
  }
  for (const auto& [right_left, right] : d_.source.stereo_pairs)
    stereo_left_of_right_[right] = right_left;
  for (const auto& [name, sensor] : d_.source.topics) {
    auto t = std::make_unique<Topic>();
    t->name = name;
    t->sensor = sensor;
    t->is_imu = sensor == d_.imu.sensor;
    t->stale = StaleTracker(static_cast<int64_t>(ros_.stale_timeout_s * 1e9));
    const auto s = d_.sensors.find(sensor);
    if (s != d_.sensors.end()) t->offset_ns = static_cast<int64_t>(s->second.time_offset_s * 1e9);
    if (t->is_imu) {
      t->accepted_types = {kImuType};
      t->expected = kImuType;
      t->offset_ns = imu_offset_ns_;
      imu_topic_ = t.get();
    } else {
      uint32_t k = kinds.count(sensor) ? kinds[sensor] : 0;
      // A stereo right camera feeds its left's plugins.
      if (stereo_left_of_right_.count(sensor) && kinds.count(stereo_left_of_right_[sensor]))
        k |= kinds[stereo_left_of_right_[sensor]];
      if (k == 0) {
        log("superodom ros: topic " + name + " (sensor '" + sensor +
            "') feeds no enabled plugin: not subscribed");
        continue;
      }
      typesForKinds(k, *t);
    }
    topics_.push_back(std::move(t));
  }
}

void LiveNode::subscribe(ros::NodeHandle& nh) {
  for (auto& tp : topics_) {
    Topic* t = tp.get();
    ros::SubscribeOptions so;
    // Large roscpp queues: the callbacks below only hand the message on, so roscpp never drops;
    // the node's own bounded queue drops, and counts.
    const uint32_t depth = t->is_imu ? 10000 : 1000;
    // The full event (not just the message): its connection header names the publisher.
    so.initByFullCallbackType<const ros::MessageEvent<const ShapeShifter>&>(
        t->name, depth, [this, t](const ros::MessageEvent<const ShapeShifter>& ev) {
          if (t->is_imu)
            onImuMessage(t, ev);
          else
            onInputMessage(t, ev);
        });
    so.callback_queue =
        t->is_imu ? static_cast<ros::CallbackQueueInterface*>(&imu_queue_) : &input_queue_;
    so.transport_hints = ros::TransportHints().tcpNoDelay();
    t->sub = nh.subscribe(so);
  }
  if (ros_.use_sim_time) {
    ros::SubscribeOptions so;
    so.init<rosgraph_msgs::Clock>("/clock", 100,
                                  [this](const rosgraph_msgs::Clock::ConstPtr& m) { onClock(m); });
    so.callback_queue = &input_queue_;
    clock_sub_ = nh.subscribe(so);
  }
}

bool LiveNode::checkType(Topic& t, const ros::MessageEvent<const ShapeShifter>& ev) {
  const std::string& type = ev.getConstMessage()->getDataType();
  if (t.accepted_types.empty()) return true;
  for (const auto& a : t.accepted_types)
    if (a == type) return true;
  ++t.wrong_type;
  bool first = false;
  {
    std::lock_guard<std::mutex> lk(t.mu);
    first = t.reported_types.insert(type).second;
  }
  if (first) {
    const std::string pub = ev.getPublisherName();
    const std::string reason = "topic " + t.name + " has type " + type + ", expected " +
                               t.expected + " (sensor '" + t.sensor + "', published by " + pub +
                               "); its messages are ignored";
    log("superodom ros: error: " + reason);
    event(newest_imu_t_.load(), "source/" + t.sensor, "failed", reason);
  }
  return false;
}

void LiveNode::onClock(const rosgraph_msgs::Clock::ConstPtr& msg) {
  const int64_t t = static_cast<int64_t>(msg->clock.toNSec());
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

void LiveNode::resetPipeline(const std::string& reason, int64_t new_t) {
  std::unique_lock<std::shared_mutex> lk(push_mu_);
  const size_t dropped = input_.clear();
  try {
    pipeline_->reset(reason);
  } catch (const std::exception& e) {
    log(std::string("superodom ros: error: reset failed: ") + e.what());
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

void LiveNode::onImuMessage(Topic* t, const ros::MessageEvent<const ShapeShifter>& ev) {
  const int64_t callback = steadyNs();
  const int64_t arrival = imu_queue_.popArrival();
  ++t->received;
  if (!checkType(*t, ev)) return;
  Measurement m;
  m.sensor = t->sensor;
  std::string why;
  bool ok = false;
  try {
    ok = rosmsg::fromImu(*ev.getConstMessage()->instantiate<sensor_msgs::Imu>(), m, why);
  } catch (const std::exception& e) {
    why = e.what();
  }
  if (!ok) {
    ++t->malformed;
    log("superodom ros: IMU message on " + t->name + " skipped: " + why);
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

void LiveNode::onInputMessage(Topic* t, const ros::MessageEvent<const ShapeShifter>& ev) {
  ++t->received;
  if (!checkType(*t, ev)) return;
  input_.push({t, ev.getConstMessage()});
}

void LiveNode::inputWorker() {
  Queued q;
  while (input_.pop(&q)) {
    try {
      pushInput(q);
    } catch (const std::exception& e) {
      ++q.topic->malformed;
      log("superodom ros: message on " + q.topic->name + " skipped: " + e.what());
    }
    q.msg.reset();
    input_.done();
  }
}

void LiveNode::pushInput(const Queued& q) {
  Topic& t = *q.topic;
  const ShapeShifter& ss = *q.msg;
  const std::string& type = ss.getDataType();
  Measurement m;
  m.sensor = t.sensor;
  std::string why;
  bool ok = true;
  if (type == kImuType) {
    ok = rosmsg::fromImu(*ss.instantiate<sensor_msgs::Imu>(), m, why);
  } else if (type == kCloudType) {
    ok = rosmsg::fromPointCloud2(*ss.instantiate<sensor_msgs::PointCloud2>(), m, why);
  } else if (type == kImageType) {
    ok = rosmsg::fromImage(*ss.instantiate<sensor_msgs::Image>(), m, why);
  } else if (type == kFixType) {
    ok = rosmsg::fromNavSatFix(*ss.instantiate<sensor_msgs::NavSatFix>(), m, why);
  } else if (type == kOdomType) {
    ok = rosmsg::fromOdometry(*ss.instantiate<nav_msgs::Odometry>(), m, why);
  } else if (type == kTwistType) {
    ok = rosmsg::fromTwistStamped(*ss.instantiate<geometry_msgs::TwistStamped>(), m, why);
  } else {
    // A generic payload, stamped with the arrival on the ROS clock (the bag source uses the
    // record time, its closest equivalent).
    m.kind = SOD_MEAS_GENERIC;
    m.t = static_cast<int64_t>(ros::Time::now().toNSec());
    m.generic.type_name = type;
    m.generic.bytes.resize(ss.size());
    ros::serialization::OStream s(m.generic.bytes.data(),
                                  static_cast<uint32_t>(m.generic.bytes.size()));
    ss.write(s);
  }
  if (!ok) {
    ++t.malformed;
    log("superodom ros: message on " + t.name + " (" + type + ") skipped: " + why);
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

void LiveNode::pushMeasurement(Measurement& m) {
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

void LiveNode::publishState(const rt::ImuState& s) {
  const ros::Time stamp = rosTime(s.t - imu_offset_ns_);
  nav_msgs::Odometry o;
  o.header.stamp = stamp;
  o.header.frame_id = ros_.odom_frame;
  o.child_frame_id = ros_.body_frame;
  o.pose.pose.position.x = s.p_W[0];
  o.pose.pose.position.y = s.p_W[1];
  o.pose.pose.position.z = s.p_W[2];
  o.pose.pose.orientation.x = s.q_WB[0];
  o.pose.pose.orientation.y = s.q_WB[1];
  o.pose.pose.orientation.z = s.q_WB[2];
  o.pose.pose.orientation.w = s.q_WB[3];
  const Eigen::Quaterniond q(s.q_WB[3], s.q_WB[0], s.q_WB[1], s.q_WB[2]);
  const Eigen::Vector3d v_B =
      q.normalized().conjugate() * Eigen::Vector3d(s.v_W[0], s.v_W[1], s.v_W[2]);
  o.twist.twist.linear.x = v_B.x();
  o.twist.twist.linear.y = v_B.y();
  o.twist.twist.linear.z = v_B.z();
  o.twist.twist.angular.x = s.omega_B[0];
  o.twist.twist.angular.y = s.omega_B[1];
  o.twist.twist.angular.z = s.omega_B[2];
  poseCovarianceToRos(s.covariance, s.q_WB, o.pose.covariance.data());
  const double dt = imu_period_ns_ > 0 ? seconds(imu_period_ns_) : 0.0;
  const double sg = d_.imu.noise.gyro_noise_density;
  twistCovarianceToRos(s.covariance, s.q_WB, s.v_W, dt > 0 ? sg * sg / dt : 0.0,
                       o.twist.covariance.data());
  odom_pub_.publish(o);
  if (tf_) {
    geometry_msgs::TransformStamped tf;
    tf.header = o.header;
    tf.child_frame_id = o.child_frame_id;
    tf.transform.translation.x = s.p_W[0];
    tf.transform.translation.y = s.p_W[1];
    tf.transform.translation.z = s.p_W[2];
    tf.transform.rotation = o.pose.pose.orientation;
    tf_->sendTransform(tf);
  }
  const int64_t arrival = t_imu_arrival_ns > 0 ? t_imu_arrival_ns : s.arrival_steady_ns;
  const int64_t now = steadyNs();
  std::lock_guard<std::mutex> lk(imu_stats_mu_);
  ++odometry_published_;
  if (arrival > 0) latency_.add(now - arrival);
  if (t_imu_callback_ns > 0) processing_.add(now - t_imu_callback_ns);
}

void LiveNode::onKeyframe(const rt::Keyframe& k) {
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
    if (Clock::now() - last_path_publish_ < std::chrono::milliseconds(500)) return;
    last_path_publish_ = Clock::now();
    path.header = p.header;
    path.poses.assign(path_.begin(), path_.end());
  }
  path_pub_.publish(path);
}

std::string LiveNode::frameOf(const std::string& frame) const {
  if (frame == "W" || frame.empty()) return ros_.odom_frame;
  if (frame == "B") return ros_.body_frame;
  const auto it = ros_.sensor_frames.find(frame);
  return it != ros_.sensor_frames.end() ? it->second : frame;
}

void LiveNode::onProduct(const rt::Product& p) {
  const std::string topic = ros_.product_prefix + "/" + p.plugin + "/" + p.name;
  ros::Publisher pub;
  {
    std::lock_guard<std::mutex> lk(product_mu_);
    auto it = product_pubs_.find(topic);
    if (it == product_pubs_.end()) {
      ros::NodeHandle nh;
      it = product_pubs_.emplace(topic, nh.advertise<sensor_msgs::PointCloud2>(topic, 2)).first;
    }
    pub = it->second;
  }
  if (pub.getNumSubscribers() == 0) return;  // nobody listens: spare the conversion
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
  pub.publish(c);
  ++products_published_;
}

void LiveNode::publishStaticTf() {
  std::vector<geometry_msgs::TransformStamped> tfs;
  for (const auto& [name, s] : d_.sensors) {
    geometry_msgs::TransformStamped tf;
    tf.header.stamp = ros::Time::now();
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
  if (!tfs.empty()) static_tf_->sendTransform(tfs);
}

void LiveNode::checkStaleness() {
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
  // The IMU itself, on the steady clock while ROS time runs (a paused bag is no fault): the
  // newest arrival at the socket, so an IMU thread that is behind is not taken for a silent IMU.
  const int64_t last = imu_queue_.newestArrival();
  const ros::Time now_ros = ros::Time::now();
  const bool ros_time_moves = now_ros != last_ros_check_;
  last_ros_check_ = now_ros;
  if (last > 0 && ros_time_moves && !imu_stale_ && steadyNs() - last > imu_stale_ns_) {
    imu_stale_ = true;
    event(imu_t + imu_offset_ns_, "source/" + d_.imu.sensor, "failed",
          "no IMU message on " + imu_topic_->name + " for more than " +
              fmt(ros_.stale_timeout_s, 2) + " s: no odometry is published until it returns");
  }
}

void LiveNode::publishDiagnostics() {
  diagnostic_msgs::DiagnosticArray a;
  a.header.stamp = ros::Time::now();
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
  const rt::CoreStats core = pipeline_->coreStats();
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
    // How the core keeps up with the IMU (report.json "core").
    kv(s, "core_steps", std::to_string(core.steps));
    kv(s, "core_merged_steps", std::to_string(core.merged_steps));
    kv(s, "core_max_lag_s", fmt(core.max_lag_s, 3));
    for (const auto& [plugin, n] : core.skipped_behind)
      kv(s, "skipped_behind_" + plugin, std::to_string(n));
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
  diag_pub_.publish(a);
}

std::string LiveNode::liveReport() {
  json live;
  std::lock_guard<std::mutex> lk(stats_mu_);
  {
    std::lock_guard<std::mutex> ik(imu_stats_mu_);
    live["latency_ms"] = {{"from", "IMU message handed over by roscpp (arrival)"},
                          {"to", "return of the odometry (and TF) publish"},
                          {"samples", latency_.count()},
                          {"median", latency_.quantileMs(0.5)},
                          {"p99", latency_.quantileMs(0.99)},
                          {"max", latency_.maxMs()},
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

bool waitForMaster(double timeout_s, std::ostream& err) {
  const auto t0 = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  double next_note = 0.0;
  while (g_signal == 0) {
    if (ros::master::check()) return true;
    const double e = elapsed();
    if (e >= timeout_s) return false;
    if (e >= next_note) {
      err << "superodom ros: no ROS master at " << ros::master::getURI()
          << " (ROS_MASTER_URI); retrying every 0.5 s for up to " << fmt(timeout_s, 1)
          << " s (source.master_timeout_s / --master-timeout), " << fmt(e, 1) << " s so far\n"
          << std::flush;
      next_note = e + 5.0;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  return false;
}

int LiveNode::run() {
  buildTopics();
  if (!imu_topic_)
    throw std::runtime_error("no topic feeds the IMU sensor '" + d_.imu.sensor + "'");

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

  ros::NodeHandle nh;
  odom_pub_ = nh.advertise<nav_msgs::Odometry>(ros_.odometry_topic, 100);
  path_pub_ = nh.advertise<nav_msgs::Path>(ros_.path_topic, 1, true);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>(ros_.diagnostics_topic, 10);
  if (ros_.publish_tf) tf_ = std::make_unique<tf2_ros::TransformBroadcaster>();
  if (ros_.publish_static_tf) {
    static_tf_ = std::make_unique<tf2_ros::StaticTransformBroadcaster>();
    publishStaticTf();
  }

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
  subscribe(nh);
  imu_spinner_ = std::make_unique<ros::AsyncSpinner>(1, imu_queue_.queue());
  input_spinner_ = std::make_unique<ros::AsyncSpinner>(1, &input_queue_);
  imu_spinner_->start();
  input_spinner_->start();

  std::string subscribed;
  for (const auto& t : topics_) subscribed += " " + t->name + " (" + t->sensor + ")";
  log("superodom ros: " + (d_.name.empty() ? opt_.config : d_.name) + ": subscribed to" +
      subscribed + "; publishing " + ros_.odometry_topic + ", " + ros_.path_topic + ", " +
      ros_.diagnostics_topic + (ros_.publish_tf ? ", /tf" : "") +
      (ros_.use_sim_time ? " (following /clock)" : ""));

  auto last_diag = Clock::now();
  const auto diag_period = std::chrono::duration<double>(ros_.diagnostics_period_s);
  while (g_signal == 0 && ros::ok()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    checkStaleness();
    const auto now = Clock::now();
    if (now - last_diag >= diag_period ||
        (diagnostics_due_ && now - last_diag >= std::chrono::milliseconds(100))) {
      diagnostics_due_ = false;
      last_diag = now;
      publishDiagnostics();
    }
  }
  const int sig = g_signal.load();
  log(std::string("superodom ros: ") +
      (sig == SIGINT    ? "SIGINT"
       : sig == SIGTERM ? "SIGTERM"
                        : "ROS shutdown") +
      ": stopping the subscribers, flushing the window");

  // Stop the input in order: no new messages, then what is queued, then the pipeline.
  for (auto& t : topics_) t->sub.shutdown();
  clock_sub_.shutdown();
  imu_spinner_->stop();
  input_spinner_->stop();
  input_.drain();
  input_.close();
  worker_.join();
  pipeline_->finish();
  publishDiagnostics();

  if (!opt_.no_output) {
    pipeline_->writeOutputs(liveReport());
    out_ << "superodom ros: outputs written to "
         << (opt_.out_dir.empty() ? pipeline_->outputDirectory() : opt_.out_dir) << "\n";
  }
  {
    std::lock_guard<std::mutex> lk(stats_mu_);
    std::lock_guard<std::mutex> ik(imu_stats_mu_);
    out_ << "superodom ros: " << imu_topic_->received.load() << " IMU messages ("
         << imu_duplicates_.load() << " duplicate, " << imu_out_of_order_.load()
         << " out of order dropped), " << odometry_published_ << " odometry published, "
         << keyframes_ << " keyframes, " << resets_ << " reset(s); latency median "
         << fmt(latency_.quantileMs(0.5), 3) << " ms, p99 " << fmt(latency_.quantileMs(0.99), 3)
         << " ms\n";
  }
  ros::shutdown();
  return 0;
}

}  // namespace

int runRosNode(const RosNodeOptions& opt, std::ostream& out, std::ostream& err) {
  const Deployment d = loadDeployment(opt.config);
  if (d.source.type != "ros") {
    throw std::runtime_error(opt.config + ": /source/type: is \"" + d.source.type +
                             "\"; superodom ros needs a live source (\"type\": \"ros\" with the "
                             "same topics; docs/live.md)");
  }
  if (opt.mode != "realtime" && opt.mode != "replay")
    throw std::runtime_error("--mode: expected realtime or replay, got '" + opt.mode + "'");
  const double timeout =
      opt.master_timeout_s >= 0 ? opt.master_timeout_s : d.source.ros.master_timeout_s;

  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  ros::init(ros::M_string{}, opt.node_name,
            ros::init_options::NoSigintHandler | ros::init_options::NoRosout);
  if (!waitForMaster(timeout, err)) {
    if (g_signal != 0) return 130;
    err << "superodom ros: error: no ROS master at " << ros::master::getURI() << " after waiting "
        << fmt(timeout, 1)
        << " s (source.master_timeout_s / --master-timeout); start one (roscore) or set "
           "ROS_MASTER_URI\n";
    return 3;
  }
  if (d.source.ros.use_sim_time) ros::param::set("/use_sim_time", true);
  LiveNode node(opt, d, out, err);
  return node.run();
}

}  // namespace superodom::ros1
