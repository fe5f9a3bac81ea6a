// The transport-independent part of the live nodes (`superodom ros`, core/ros1, and
// `superodom ros2`, core/ros2live): what turns a deployment's live source into pipeline input
// and the pipeline's outputs into ROS messages, whatever carries them.
//
//  - input: which message types each topic may carry (from the measurement kinds its sensor's
//    plugins consume), the IMU order gate and the reset on a stream or /clock jumping back, a
//    bounded per-sensor queue and the worker that converts and pushes the other sensors'
//    messages, stereo pairing, each sensor's staleness (a health event when it stops);
//  - output: nav_msgs/Odometry at IMU rate with its covariance, the odom -> body TF, the static
//    body -> sensor TFs, the keyframe nav_msgs/Path, plugin products as sensor_msgs/PointCloud2,
//    diagnostic_msgs/DiagnosticArray, and the report.json "live" block (latency, counters,
//    events) written at shutdown.
//
// Messages are the ROS 1 message structs on both transports: ROS 1 publishes them as they are,
// the DDS transport serialises them through core/dds's views (the ROS 2 messages used here have
// the same fields). A transport implements LiveTransport (publishing, its clock, its type names)
// and feeds LiveCore from its subscriptions. Threads: docs/architecture.md ("Live node").
#pragma once

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Odometry.h>
#include <nav_msgs/Path.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/PointCloud2.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <iosfwd>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <shared_mutex>
#include <string>
#include <superodom/runtime.hpp>
#include <thread>
#include <vector>

#include "core/config/deployment.h"
#include "core/io/measurement.h"
#include "core/ros1/live_input.h"

namespace superodom {
namespace live {

// The message types a live topic can carry, named by each transport in its own spelling
// ("sensor_msgs/Imu" on ROS 1, "sensor_msgs/msg/Imu" on ROS 2).
enum class MsgKind { kImu, kPointCloud2, kImage, kNavSatFix, kOdometry, kTwistStamped };

int64_t steadyNs();

// What the core asks of a transport. Publishing calls come from the IMU thread (odometry, TF),
// the pipeline's core thread (path, health), the plugins' workers (products) and the main
// thread (diagnostics, static TF): implementations must be thread-safe.
class LiveTransport {
 public:
  virtual ~LiveTransport() = default;
  virtual std::string typeName(MsgKind kind) const = 0;
  // The node's clock for stamps that have no sensor time (diagnostics, static TF, generic
  // payloads): ROS time, which follows /clock with use_sim_time [ns].
  virtual int64_t nowNs() const = 0;
  virtual void publishOdometry(const nav_msgs::Odometry& odometry) = 0;
  virtual void publishTf(const geometry_msgs::TransformStamped& transform) = 0;
  virtual void publishStaticTf(const std::vector<geometry_msgs::TransformStamped>& transforms) = 0;
  virtual void publishPath(const nav_msgs::Path& path) = 0;
  // False when nobody subscribes to the product topic (the conversion is then spared).
  virtual bool productWanted(const std::string& topic) = 0;
  virtual void publishProduct(const std::string& topic, const sensor_msgs::PointCloud2& cloud) = 0;
  virtual void publishDiagnostics(const diagnostic_msgs::DiagnosticArray& array) = 0;
};

// One subscribed topic and its counters (atomic: read by the main thread for diagnostics).
struct LiveTopic {
  std::string name;               // the ROS topic
  std::string sensor;             // the deployment's sensor name
  std::vector<MsgKind> accepted;  // empty: any type (a generic payload)
  std::string expected;           // in words, the transport's type names ("a or b")
  bool is_imu = false;
  int64_t offset_ns = 0;  // the sensor's deployment time offset (staleness in host time)
  std::atomic<uint64_t> received{0}, pushed{0}, dropped_queue{0}, wrong_type{0}, malformed{0},
      dropped_reset{0};
  std::mutex mu;                         // guards the two below
  std::set<std::string> reported_types;  // wrong types already reported (one error each)
  ros1::StaleTracker stale{0};
};

// A non-IMU message waiting in the input queue, converted to a measurement by the worker.
class LivePayload {
 public:
  virtual ~LivePayload() = default;
  // Fills kind, t and the payload of `out` (not its sensor); false with the reason otherwise.
  virtual bool toMeasurement(Measurement& out, std::string& why) const = 0;
  virtual std::string typeName() const = 0;
};

struct LiveOptions {
  std::string config;             // deployment JSON
  std::string out_dir;            // overrides output.directory when not empty
  bool no_output = false;         // write no output files at shutdown
  std::string mode = "realtime";  // the pipeline's mode ("replay": every push to completion)
  bool wait_for_plugins = false;  // Options::rate 0: each IMU sample waits for the plugins
  bool verbose = false;           // plugin info/debug logs too
  std::string log_prefix;         // "superodom ros", "superodom ros2"
  // Where the latency is measured from, in the report's words.
  std::string arrival_from = "IMU message handed over by the transport (arrival)";
};

class LiveCore {
 public:
  LiveCore(const LiveOptions& options, const Deployment& deployment, LiveTransport& transport,
           std::ostream& out, std::ostream& err);
  ~LiveCore();
  LiveCore(const LiveCore&) = delete;
  LiveCore& operator=(const LiveCore&) = delete;

  // The topics to subscribe to (the IMU's first), from the deployment and the plugins'
  // descriptors; a topic whose sensor feeds no enabled plugin is left out (and logged).
  // Throws std::runtime_error when no topic feeds the IMU.
  void buildTopics();
  const std::vector<std::unique_ptr<LiveTopic>>& topics() const { return topics_; }
  LiveTopic* imuTopic() const { return imu_topic_; }

  // Builds and starts the pipeline, publishes the static TF, starts the input worker.
  void start();

  // --- input, from the transport's threads
  // Counts the message; false (and, once per type, an error naming the topic, both types and
  // the publisher, and a health event) when its type is not one the topic accepts.
  bool checkType(LiveTopic& topic, const std::string& type, const std::string& publisher);
  // The transport saw a publisher of the wrong type before any message (a ROS 2 endpoint of
  // another type never delivers): the same error and event, counted once per type.
  void reportWrongType(LiveTopic& topic, const std::string& type, const std::string& publisher);
  // An IMU message arrived at the process at `arrival_ns` (steady clock), whether or not it has
  // been handed to onImuMessage yet (for the IMU's own staleness).
  void imuArrived(int64_t arrival_ns) { newest_imu_arrival_ = arrival_ns; }
  // An IMU message, on the transport's IMU thread: order gate, push, odometry publication
  // (latency from `arrival_ns`; `callback_ns` the entry of the transport's callback).
  void onImuMessage(LiveTopic* topic, const sensor_msgs::Imu& msg, int64_t arrival_ns,
                    int64_t callback_ns);
  // A message of any other topic (its type checked): queued for the input worker.
  void onInputMessage(LiveTopic* topic, std::shared_ptr<const LivePayload> payload);
  // A message that could not be decoded into its type.
  void onMalformed(LiveTopic* topic, const std::string& why);
  // /clock (use_sim_time) [ns]: a jump back resets the pipeline.
  void onClock(int64_t t_ns);

  // --- the main thread
  // Staleness and diagnostics; call every ~20 ms.
  void tick();
  // Stops the input (the transport has stopped its subscriptions): drains the queue, finishes
  // the pipeline, publishes the last diagnostics, writes the outputs, prints the summary.
  void finish(const std::string& why);
  // A health event of the node's own (logged, in the report and on /diagnostics).
  void event(int64_t t, const std::string& module, const std::string& state,
             const std::string& reason);
  void log(const std::string& line);

 private:
  void inputWorker();
  void pushInput(LiveTopic& topic, const LivePayload& payload);
  void pushMeasurement(Measurement& m);
  void resetPipeline(const std::string& reason, int64_t new_t);
  void publishState(const runtime::ImuState& s);
  void onKeyframe(const runtime::Keyframe& k);
  void onProduct(const runtime::Product& p);
  void publishStaticTf();
  void publishDiagnostics();
  void checkStaleness();
  std::string frameOf(const std::string& frame) const;
  std::string liveReport();
  std::string typeWords(const std::vector<MsgKind>& kinds) const;

  struct Queued {
    LiveTopic* topic;
    std::shared_ptr<const LivePayload> payload;
  };
  // Bounded FIFO of the non-IMU messages, at most `cap` per sensor (the oldest of that sensor
  // is dropped when a new one arrives at a full queue).
  class InputQueue {
   public:
    explicit InputQueue(size_t cap) : cap_(cap) {}
    void push(Queued q);
    bool pop(Queued* out);  // blocks until an item or close(); false when closed and empty
    void done();
    size_t clear();  // drops everything queued (counted per topic); returns how many
    void drain();    // waits until everything queued has been pushed
    void close();

   private:
    size_t cap_;
    std::mutex mu_;
    std::condition_variable cv_, idle_cv_;
    std::deque<Queued> items_;
    std::map<LiveTopic*, size_t> per_topic_;
    int busy_ = 0;
    bool closed_ = false;
  };

  const LiveOptions& opt_;
  const Deployment& d_;
  const RosSourceConfig& ros_;
  LiveTransport& tx_;
  std::ostream& out_;
  std::ostream& err_;
  std::mutex log_mu_;

  std::unique_ptr<runtime::Pipeline> pipeline_;
  // Pushes hold it shared, reset() exclusively: a reset never interleaves with a push.
  std::shared_mutex push_mu_;

  std::vector<std::unique_ptr<LiveTopic>> topics_;
  LiveTopic* imu_topic_ = nullptr;
  std::map<std::string, std::string> stereo_left_of_right_;  // right sensor -> left sensor
  std::map<std::string, std::shared_ptr<Measurement>> stereo_pending_;  // by sensor
  uint64_t stereo_unpaired_ = 0;

  std::mutex imu_mu_;  // guards imu_gate_ (IMU thread; reset from the /clock callback)
  ros1::ImuOrderGate imu_gate_;
  ros1::ClockJumpDetector clock_jump_;
  std::mutex clock_mu_;  // guards clock_jump_ (/clock callback, reset)
  int64_t imu_offset_ns_ = 0;
  int64_t imu_period_ns_ = 0;  // the newest accepted interval
  std::atomic<int64_t> newest_imu_t_{0};
  std::atomic<int64_t> newest_imu_arrival_{0};
  std::atomic<bool> imu_stale_{false};
  int64_t imu_stale_ns_;
  std::atomic<uint64_t> imu_duplicates_{0}, imu_out_of_order_{0};  // copies of the gate's
  int64_t last_clock_check_ = 0;

  InputQueue input_;
  std::thread worker_;

  // Outputs and statistics. The IMU thread takes only imu_stats_mu_ (after stats_mu_ where both
  // are held), and only for the counters: nothing it waits for is held long.
  std::mutex stats_mu_;
  std::mutex imu_stats_mu_;
  ros1::LatencyHistogram latency_;     // arrival -> odometry published
  ros1::LatencyHistogram processing_;  // IMU callback entry -> odometry published
  uint64_t odometry_published_ = 0;
  std::atomic<uint64_t> keyframes_{0};
  std::atomic<uint64_t> products_published_{0};
  uint64_t resets_ = 0;
  std::mutex path_mu_;  // the path is copied for each publication: not under stats_mu_
  std::deque<geometry_msgs::PoseStamped> path_;
  int64_t last_path_publish_ns_ = 0;
  std::vector<runtime::HealthEvent> events_;  // the node's own and the pipeline's, capped
  uint64_t events_dropped_ = 0;
  std::map<std::string, runtime::HealthEvent> latest_health_;  // by module
  std::atomic<bool> diagnostics_due_{false};
  int64_t last_diag_ns_ = 0;
};

}  // namespace live
}  // namespace superodom
