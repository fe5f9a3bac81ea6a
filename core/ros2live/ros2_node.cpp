// The live ROS 2 node over Cyclone DDS. Threads (docs/architecture.md, "Live node"):
//  - Cyclone's receive threads run the readers' listeners: an IMU sample is stamped (arrival)
//    and converted, then queued for the IMU thread; any other sample is converted and queued in
//    the live core's bounded per-sensor queue for its input worker. Nothing there waits for the
//    pipeline, so DDS reception never stalls behind a solve or a plugin.
//  - IMU thread: pushes each IMU sample into the pipeline, whose IMU-rate state comes back
//    synchronously on this thread and is published (Odometry, TF) before the next sample.
//  - input worker (live core): converts queued messages into measurements and pushes them.
//  - main thread: signals, discovery (a publisher of the wrong type or an incompatible QoS),
//    staleness, diagnostics, and at the end finish() + writeOutputs().
//  - the pipeline's own threads; products, keyframes and health events are published from them
//    (dds_write is thread-safe).
#include "core/ros2live/ros2_node.h"

#include <signal.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <ostream>
#include <set>
#include <thread>

#include "core/config/deployment.h"
#include "core/dds/dds_transport.h"
#include "core/dds/ros2_convert.h"
#include "core/io/ros_message_convert.h"
#include "core/live/live_core.h"
#include "rosgraph_msgs.h"

namespace superodom::ros2live {
namespace {

using dds::QosProfile;
using live::LiveTopic;
using live::MsgKind;

std::atomic<int> g_signal{0};
void onSignal(int sig) {
  if (g_signal.exchange(sig) != 0) {
    // A second signal while flushing: stop at once. The unpublished outputs go (a set being
    // published is completed by the next run); the previous outputs stay as they were.
    runtime::discardUnpublishedOutputs();
    signal(sig, SIG_DFL);
    raise(sig);
  }
}

int64_t wallNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The DDS type of each message kind, and its ROS 2 name.
const dds_topic_descriptor_t* descriptorOf(MsgKind k) {
  switch (k) {
    case MsgKind::kImu:
      return &sensor_msgs_msg_dds__Imu__desc;
    case MsgKind::kPointCloud2:
      return &sensor_msgs_msg_dds__PointCloud2__desc;
    case MsgKind::kImage:
      return &sensor_msgs_msg_dds__Image__desc;
    case MsgKind::kNavSatFix:
      return &sensor_msgs_msg_dds__NavSatFix__desc;
    case MsgKind::kOdometry:
      return &nav_msgs_msg_dds__Odometry__desc;
    case MsgKind::kTwistStamped:
      return &geometry_msgs_msg_dds__TwistStamped__desc;
  }
  return nullptr;
}

// A received sample, converted to its ROS 1 struct, waiting for the input worker.
template <class Dds, class Msg, bool (*From)(const Msg&, Measurement&, std::string&)>
class Payload : public live::LivePayload {
 public:
  Payload(const void* sample, const char* dds_type) : type_(dds_type) {
    dds::toRos1(*static_cast<const Dds*>(sample), msg_);
  }
  bool toMeasurement(Measurement& out, std::string& why) const override {
    return From(msg_, out, why);
  }
  std::string typeName() const override { return dds::ros2TypeName(type_); }

 private:
  const char* type_;
  Msg msg_;
};

std::shared_ptr<const live::LivePayload> makePayload(MsgKind k, const void* s) {
  using namespace rosmsg;
  const char* type = descriptorOf(k)->m_typename;
  switch (k) {
    case MsgKind::kImu:
      return std::make_shared<Payload<sensor_msgs_msg_dds__Imu_, sensor_msgs::Imu, &fromImu>>(s,
                                                                                              type);
    case MsgKind::kPointCloud2:
      return std::make_shared<
          Payload<sensor_msgs_msg_dds__PointCloud2_, sensor_msgs::PointCloud2, &fromPointCloud2>>(
          s, type);
    case MsgKind::kImage:
      return std::make_shared<Payload<sensor_msgs_msg_dds__Image_, sensor_msgs::Image, &fromImage>>(
          s, type);
    case MsgKind::kNavSatFix:
      return std::make_shared<
          Payload<sensor_msgs_msg_dds__NavSatFix_, sensor_msgs::NavSatFix, &fromNavSatFix>>(s,
                                                                                            type);
    case MsgKind::kOdometry:
      return std::make_shared<
          Payload<nav_msgs_msg_dds__Odometry_, nav_msgs::Odometry, &fromOdometry>>(s, type);
    case MsgKind::kTwistStamped:
      return std::make_shared<Payload<geometry_msgs_msg_dds__TwistStamped_,
                                      geometry_msgs::TwistStamped, &fromTwistStamped>>(s, type);
  }
  return nullptr;
}

// A ROS 2 topic name for a product: plugin names may hold '-' or '.', which ROS 2 names may not.
std::string productTopicName(const std::string& topic) {
  std::string s = topic;
  for (char& c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/')) c = '_';
  return s;
}

std::string words(const QosProfile& q) {
  return std::string(q.reliability == QosProfile::Reliability::kReliable ? "reliable"
                                                                         : "best effort") +
         ", " +
         (q.durability == QosProfile::Durability::kTransientLocal ? "transient local" : "volatile");
}

// The subscription QoS of a topic: ROS 2's sensor-data profile, with the deployment's overrides.
QosProfile inputQos(const RosSourceConfig& ros, const std::string& topic, QosProfile q) {
  const auto it = ros.qos.find(topic);
  if (it == ros.qos.end()) return q;
  if (it->second.reliability == "reliable") q.reliability = QosProfile::Reliability::kReliable;
  if (it->second.reliability == "best_effort") q.reliability = QosProfile::Reliability::kBestEffort;
  if (it->second.durability == "transient_local")
    q.durability = QosProfile::Durability::kTransientLocal;
  if (it->second.durability == "volatile") q.durability = QosProfile::Durability::kVolatile;
  if (it->second.depth > 0) q.depth = it->second.depth;
  return q;
}

// ------------------------------------------------------------------ publishing
class DdsTransport : public live::LiveTransport {
 public:
  DdsTransport(dds::Participant& p, const RosSourceConfig& ros) : p_(p), ros_(ros) {
    // Reliable, volatile, deep enough for bursts of IMU-rate states.
    odom_ = std::make_unique<dds::Writer>(
        p, &nav_msgs_msg_dds__Odometry__desc, ros.odometry_topic,
        QosProfile{QosProfile::Reliability::kReliable, QosProfile::Durability::kVolatile, 100});
    // Latched, as the ROS 1 node's path: a late subscriber gets the newest path.
    path_ = std::make_unique<dds::Writer>(
        p, &nav_msgs_msg_dds__Path__desc, ros.path_topic,
        QosProfile{QosProfile::Reliability::kReliable, QosProfile::Durability::kTransientLocal, 1});
    diag_ = std::make_unique<dds::Writer>(p, &diagnostic_msgs_msg_dds__DiagnosticArray__desc,
                                          ros.diagnostics_topic, QosProfile::defaults());
    if (ros.publish_tf)
      tf_ = std::make_unique<dds::Writer>(p, &tf2_msgs_msg_dds__TFMessage__desc, "/tf",
                                          QosProfile::tf());
    if (ros.publish_static_tf)
      tf_static_ = std::make_unique<dds::Writer>(p, &tf2_msgs_msg_dds__TFMessage__desc,
                                                 "/tf_static", QosProfile::tfStatic());
  }

  std::string typeName(MsgKind k) const override {
    return dds::ros2TypeName(descriptorOf(k)->m_typename);
  }
  int64_t nowNs() const override {
    if (ros_.use_sim_time) return clock_ns_.load();  // 0 until /clock has run
    return wallNs();
  }
  void setClock(int64_t t) { clock_ns_ = t; }

  void publishOdometry(const nav_msgs::Odometry& o) override {
    odom_->write(dds::OdometryView(o).sample());
  }
  void publishTf(const geometry_msgs::TransformStamped& t) override {
    if (!tf_) return;
    tf2_msgs::TFMessage m;
    m.transforms.push_back(t);
    tf_->write(dds::TfView(m).sample());
  }
  void publishStaticTf(const std::vector<geometry_msgs::TransformStamped>& ts) override {
    if (!tf_static_) return;
    tf2_msgs::TFMessage m;
    m.transforms = ts;  // all in one message, as tf2_ros's static broadcaster sends them
    tf_static_->write(dds::TfView(m).sample());
  }
  void publishPath(const nav_msgs::Path& path) override {
    path_->write(dds::PathView(path).sample());
  }
  bool productWanted(const std::string& topic) override {
    return product(topic).matchedReaders() > 0;
  }
  void publishProduct(const std::string& topic, const sensor_msgs::PointCloud2& c) override {
    product(topic).write(dds::PointCloud2View(c).sample());
  }
  void publishDiagnostics(const diagnostic_msgs::DiagnosticArray& a) override {
    diag_->write(dds::DiagnosticArrayView(a).sample());
  }
  uint64_t writeFailures() {
    uint64_t n = odom_->failures() + path_->failures() + diag_->failures();
    if (tf_) n += tf_->failures();
    if (tf_static_) n += tf_static_->failures();
    std::lock_guard<std::mutex> lk(product_mu_);
    for (auto& [t, w] : products_) n += w->failures();
    return n;
  }

 private:
  dds::Writer& product(const std::string& topic) {
    std::lock_guard<std::mutex> lk(product_mu_);
    auto it = products_.find(topic);
    if (it == products_.end()) {
      // Reliable, two deep: rviz2 subscribes reliable by default.
      it = products_
               .emplace(topic,
                        std::make_unique<dds::Writer>(
                            p_, &sensor_msgs_msg_dds__PointCloud2__desc, productTopicName(topic),
                            QosProfile{QosProfile::Reliability::kReliable,
                                       QosProfile::Durability::kVolatile, 2}))
               .first;
    }
    return *it->second;
  }

  dds::Participant& p_;
  const RosSourceConfig& ros_;
  std::unique_ptr<dds::Writer> odom_, path_, diag_, tf_, tf_static_;
  std::mutex product_mu_;
  std::map<std::string, std::unique_ptr<dds::Writer>> products_;
  std::atomic<int64_t> clock_ns_{0};
};

// ------------------------------------------------------------------ the IMU thread's queue
// FIFO between the IMU reader's listener and the IMU thread. Bounded (25 s at 400 Hz): beyond,
// the oldest sample is dropped and counted, so a stalled pipeline cannot grow memory.
class ImuQueue {
 public:
  struct Item {
    sensor_msgs::Imu msg;
    int64_t arrival_ns;
  };
  explicit ImuQueue(LiveTopic* topic) : topic_(topic) {}
  void push(Item item) {
    {
      std::lock_guard<std::mutex> lk(mu_);
      if (closed_) return;
      if (items_.size() >= kCap) {
        items_.pop_front();
        ++topic_->dropped_queue;
      }
      items_.push_back(std::move(item));
    }
    cv_.notify_one();
  }
  bool pop(Item* out) {
    std::unique_lock<std::mutex> lk(mu_);
    cv_.wait(lk, [&] { return closed_ || !items_.empty(); });
    if (items_.empty()) return false;
    *out = std::move(items_.front());
    items_.pop_front();
    return true;
  }
  // No new items; pop() returns what is queued, then false.
  void close() {
    {
      std::lock_guard<std::mutex> lk(mu_);
      closed_ = true;
    }
    cv_.notify_all();
  }

 private:
  static constexpr size_t kCap = 10000;
  LiveTopic* topic_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Item> items_;
  bool closed_ = false;
};

// ------------------------------------------------------------------ the node
class Ros2Node {
 public:
  Ros2Node(const Ros2NodeOptions& opt, const Deployment& d, uint32_t domain, std::ostream& out,
           std::ostream& err)
      : d_(d),
        ros_(d.source.ros),
        domain_(domain),
        participant_(domain, ros_.network_interface),
        transport_(participant_, ros_) {
    lopt_.config = opt.config;
    lopt_.out_dir = opt.out_dir;
    lopt_.no_output = opt.no_output;
    lopt_.mode = opt.mode;
    lopt_.wait_for_plugins = opt.wait_for_plugins;
    lopt_.verbose = opt.verbose;
    lopt_.log_prefix = "superodom ros2";
    lopt_.arrival_from = "IMU sample handed over by Cyclone DDS (the reader's listener)";
    core_ = std::make_unique<live::LiveCore>(lopt_, d, transport_, out, err);
  }

  int run();

 private:
  void subscribe();
  void checkPublications();

  const Deployment& d_;
  const RosSourceConfig& ros_;
  uint32_t domain_;
  live::LiveOptions lopt_;
  dds::Participant participant_;
  DdsTransport transport_;
  std::unique_ptr<live::LiveCore> core_;
  std::unique_ptr<ImuQueue> imu_queue_;
  std::thread imu_thread_;
  // Readers per topic (one per accepted type) and the DDS type names each topic accepts.
  std::vector<std::unique_ptr<dds::Reader>> readers_;
  std::map<std::string, std::pair<LiveTopic*, std::set<std::string>>> by_dds_topic_;
  std::map<std::string, QosProfile> reader_qos_;  // by DDS topic
  std::unique_ptr<dds::Reader> clock_reader_;
  std::unique_ptr<dds::PublicationMonitor> monitor_;
  std::set<std::string> qos_reported_;  // topic + publisher
};

void Ros2Node::subscribe() {
  for (const auto& tp : core_->topics()) {
    LiveTopic* t = tp.get();
    if (t->accepted.empty()) {
      throw std::runtime_error(
          "topic " + t->name + " (sensor '" + t->sensor +
          "') feeds a plugin that takes generic payloads of any type; superodom ros2 subscribes "
          "with a DDS type per topic and has none for it (use sensor data types, or superodom "
          "ros)");
    }
    const std::string dds_topic = dds::ros2TopicName(t->name);
    const QosProfile qos = inputQos(ros_, t->name, QosProfile::sensorData());
    reader_qos_[dds_topic] = qos;
    auto& entry = by_dds_topic_[dds_topic];
    entry.first = t;
    for (MsgKind k : t->accepted) {
      entry.second.insert(descriptorOf(k)->m_typename);
      dds::Reader::Callback cb;
      if (t->is_imu) {
        cb = [this, t](const void* s, const dds_sample_info_t&) {
          const int64_t arrival = live::steadyNs();
          core_->imuArrived(arrival);
          ++t->received;
          ImuQueue::Item item;
          dds::toRos1(*static_cast<const sensor_msgs_msg_dds__Imu_*>(s), item.msg);
          item.arrival_ns = arrival;
          imu_queue_->push(std::move(item));
        };
      } else {
        cb = [this, t, k](const void* s, const dds_sample_info_t&) {
          ++t->received;
          core_->onInputMessage(t, makePayload(k, s));
        };
      }
      readers_.push_back(
          std::make_unique<dds::Reader>(participant_, descriptorOf(k), t->name, qos, cb));
    }
  }
  if (ros_.use_sim_time) {
    // rclcpp's ClockQoS: best effort, keep last 1.
    const QosProfile qos = inputQos(
        ros_, "/clock",
        QosProfile{QosProfile::Reliability::kBestEffort, QosProfile::Durability::kVolatile, 1});
    reader_qos_["rt/clock"] = qos;
    clock_reader_ = std::make_unique<dds::Reader>(
        participant_, &rosgraph_msgs_msg_dds__Clock__desc, "/clock", qos,
        [this](const void* s, const dds_sample_info_t&) {
          const auto* c = static_cast<const rosgraph_msgs_msg_dds__Clock_*>(s);
          const int64_t t = static_cast<int64_t>(c->clock.sec) * 1000000000 + c->clock.nanosec;
          transport_.setClock(t);
          core_->onClock(t);
        });
  }
}

// A writer on a subscribed topic whose type differs never matches (DDS delivers nothing): the
// error names the topic, both types and the publisher. A writer whose QoS cannot serve the
// subscription (best effort for a reliable reader, volatile for a transient-local one) is one
// failed health event naming both.
void Ros2Node::checkPublications() {
  for (const dds::DiscoveredWriter& w : monitor_->take()) {
    const auto it = by_dds_topic_.find(w.topic);
    if (it != by_dds_topic_.end()) {
      LiveTopic* t = it->second.first;
      if (!it->second.second.count(w.type)) {
        ++t->wrong_type;
        core_->reportWrongType(*t, dds::ros2TypeName(w.type), w.publisher);
        continue;
      }
    }
    const auto q = reader_qos_.find(w.topic);
    if (q == reader_qos_.end()) continue;
    const bool rel_ok = q->second.reliability == QosProfile::Reliability::kBestEffort ||
                        w.qos.reliability == QosProfile::Reliability::kReliable;
    const bool dur_ok = q->second.durability == QosProfile::Durability::kVolatile ||
                        w.qos.durability == QosProfile::Durability::kTransientLocal;
    if ((rel_ok && dur_ok) || !qos_reported_.insert(w.topic + " " + w.publisher).second) continue;
    const std::string topic = w.topic.substr(2);  // "rt/imu" -> "/imu"
    const std::string sensor = it != by_dds_topic_.end() ? it->second.first->sensor : "clock";
    core_->event(0, "source/" + sensor, "failed",
                 "topic " + topic + " is published " + words(w.qos) + " by " + w.publisher +
                     ", the subscription asks " + words(q->second) +
                     ": DDS matches neither way, no message arrives (source.qos overrides the "
                     "subscription's QoS)");
  }
}

int Ros2Node::run() {
  core_->buildTopics();
  imu_queue_ = std::make_unique<ImuQueue>(core_->imuTopic());
  core_->start();
  LiveTopic* imu = core_->imuTopic();
  imu_thread_ = std::thread([this, imu] {
    ImuQueue::Item item;
    while (imu_queue_->pop(&item))
      core_->onImuMessage(imu, item.msg, item.arrival_ns, live::steadyNs());
  });
  monitor_ = std::make_unique<dds::PublicationMonitor>(participant_);
  subscribe();

  std::string subscribed;
  for (const auto& t : core_->topics()) subscribed += " " + t->name + " (" + t->sensor + ")";
  core_->log("superodom ros2: " + (d_.name.empty() ? lopt_.config : d_.name) + ": DDS domain " +
             std::to_string(domain_) + " on " + ros_.network_interface + "; subscribed to" +
             subscribed + "; publishing " + ros_.odometry_topic + ", " + ros_.path_topic + ", " +
             ros_.diagnostics_topic + (ros_.publish_tf ? ", /tf" : "") +
             (ros_.publish_static_tf ? ", /tf_static" : "") +
             (ros_.use_sim_time ? " (following /clock)" : ""));

  while (g_signal == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    checkPublications();
    core_->tick();
  }
  const int sig = g_signal.load();
  // Stop the input in order: no new samples (deleting a reader waits for its listener), then
  // the IMU samples queued, then the core's queue and the pipeline.
  clock_reader_.reset();
  readers_.clear();
  imu_queue_->close();
  imu_thread_.join();
  core_->finish(sig == SIGINT ? "SIGINT" : "SIGTERM");
  if (const uint64_t f = transport_.writeFailures())
    core_->log("superodom ros2: " + std::to_string(f) + " sample(s) DDS refused to send");
  return 0;
}

uint32_t domainOf(const Ros2NodeOptions& opt, const Deployment& d) {
  if (opt.domain_id >= 0) return static_cast<uint32_t>(opt.domain_id);
  if (d.source.ros.domain_id >= 0) return static_cast<uint32_t>(d.source.ros.domain_id);
  const char* env = std::getenv("ROS_DOMAIN_ID");
  if (!env || !*env) return 0;
  char* end = nullptr;
  const long v = std::strtol(env, &end, 10);
  if (*end != '\0' || v < 0 || v > 232)
    throw std::runtime_error(std::string("ROS_DOMAIN_ID: expected an integer in [0, 232], got '") +
                             env + "'");
  return static_cast<uint32_t>(v);
}

}  // namespace

int runRos2Node(const Ros2NodeOptions& opt, std::ostream& out, std::ostream& err) {
  const Deployment d = loadDeployment(opt.config);
  if (d.source.type != "ros2") {
    throw std::runtime_error(opt.config + ": /source/type: is \"" + d.source.type +
                             "\"; superodom ros2 needs a live ROS 2 source (\"type\": \"ros2\" "
                             "with the same topics; docs/ros2.md)");
  }
  if (opt.mode != "realtime" && opt.mode != "replay")
    throw std::runtime_error("--mode: expected realtime or replay, got '" + opt.mode + "'");
  const uint32_t domain = domainOf(opt, d);

  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  Ros2Node node(opt, d, domain, out, err);
  return node.run();
}

}  // namespace superodom::ros2live
