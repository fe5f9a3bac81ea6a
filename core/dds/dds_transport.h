// ROS 2 on the wire through Cyclone DDS, without rclcpp. A ROS 2 topic "/name" is the DDS topic
// "rt/name" whose type is the message's IDL type ("sensor_msgs::msg::dds_::Imu_", idl/*.idl),
// serialised as XCDR1 little-endian CDR — what ROS 2's rmw_cyclonedds_cpp (Humble and later)
// puts on the wire. A Participant is confined to one network interface (the loopback by
// default) and one DDS domain (a ROS_DOMAIN_ID); Writer and Reader carry ROS 2's QoS profiles.
#pragma once

#include <dds/dds.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom::dds {

// The three QoS policies ROS 2 exposes per topic (rmw_qos_profile_t) that decide whether two
// endpoints match and what a late joiner receives.
struct QosProfile {
  enum class Reliability { kBestEffort, kReliable };
  enum class Durability { kVolatile, kTransientLocal };
  Reliability reliability = Reliability::kReliable;
  Durability durability = Durability::kVolatile;
  int depth = 10;  // KEEP_LAST history depth

  // rclcpp::SensorDataQoS: best effort, volatile, keep last 5.
  static QosProfile sensorData() { return {Reliability::kBestEffort, Durability::kVolatile, 5}; }
  // rclcpp::QoS(10), the default for publishers and subscriptions: reliable, volatile.
  static QosProfile defaults() { return {Reliability::kReliable, Durability::kVolatile, 10}; }
  // tf2_ros's static broadcaster / listener: reliable, transient local, keep last 1 — a late
  // subscriber still receives the static transforms.
  static QosProfile tfStatic() { return {Reliability::kReliable, Durability::kTransientLocal, 1}; }
  // tf2_ros's dynamic broadcaster: reliable, volatile, keep last 100.
  static QosProfile tf() { return {Reliability::kReliable, Durability::kVolatile, 100}; }
};

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "/imu" or "imu" -> "rt/imu" (names are absolute in the root namespace, as a node without a
// namespace resolves them). Throws Error on an empty name or one that is not a valid ROS 2
// topic name (characters other than [A-Za-z0-9_/~], a "//", a trailing "/").
std::string ros2TopicName(const std::string& ros_topic);

// A DDS domain participant on one interface. The domain is created from an XML configuration
// naming the interface, so nothing is sent on any other network; discovery uses multicast on
// that interface.
class Participant {
 public:
  explicit Participant(uint32_t domain_id, const std::string& network_interface = "lo");
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;
  dds_entity_t handle() const { return participant_; }
  uint32_t domainId() const { return domain_id_; }

 private:
  uint32_t domain_id_;
  dds_entity_t participant_ = 0;
};

// A topic writer for one IDL type. write() serialises the sample (XCDR1) and sends it; it never
// blocks longer than the reliability's max blocking time (100 ms) when a reliable reader lags.
class Writer {
 public:
  Writer(Participant& participant, const dds_topic_descriptor_t* type, const std::string& ros_topic,
         const QosProfile& qos);
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;
  // Returns false (and counts it) when DDS refused the sample, e.g. a timeout on a full history.
  bool write(const void* sample);
  // Readers matched so far (publication_matched status).
  uint32_t matchedReaders() const;
  uint64_t failures() const { return failures_.load(); }
  const std::string& topic() const { return topic_; }

 private:
  std::string topic_;
  dds_entity_t topic_entity_ = 0;
  dds_entity_t writer_ = 0;
  std::atomic<uint64_t> failures_{0};
};

// A topic reader for one IDL type. The callback runs on a Cyclone listener thread for every
// sample taken (valid data only), with the sample (of the IDL type) and its source timestamp.
class Reader {
 public:
  using Callback = std::function<void(const void* sample, const dds_sample_info_t& info)>;
  Reader(Participant& participant, const dds_topic_descriptor_t* type, const std::string& ros_topic,
         const QosProfile& qos, Callback on_sample);
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;
  uint32_t matchedWriters() const;
  // Samples the reader lost (sample_lost status: best-effort gaps, a full history).
  uint64_t samplesLost() const;
  const std::string& topic() const { return topic_; }
  // Callbacks that threw (the exception is swallowed: it cannot cross the DDS thread).
  uint64_t callbackFailures() const { return callback_failures_; }
  // Takes whatever is queued and runs the callback on it (also what the listener does).
  void drain();

 private:
  static void onDataAvailable(dds_entity_t reader, void* self);
  std::string topic_;
  const dds_topic_descriptor_t* type_;
  Callback on_sample_;
  dds_entity_t topic_entity_ = 0;
  dds_entity_t reader_ = 0;
  std::atomic<uint64_t> callback_failures_{0};
};

// "sensor_msgs::msg::dds_::Imu_" -> "sensor_msgs/msg/Imu", the name `ros2 topic info` shows;
// a DDS type name not of that form is returned unchanged.
std::string ros2TypeName(const std::string& dds_type_name);

// A writer as discovery announced it (the DCPSPublication built-in topic), local or remote.
struct DiscoveredWriter {
  std::string topic;      // DDS topic name ("rt/imu")
  std::string type;       // DDS type name ("sensor_msgs::msg::dds_::Imu_")
  QosProfile qos;         // its reliability, durability and history depth
  std::string publisher;  // "<process> (pid <n>) on <host>", or its participant's GUID
};

// Follows the writers that appear in the participant's domain, so that a topic published with
// another type than the one subscribed to (which DDS never matches, so no sample arrives) or
// with an incompatible QoS can be reported by name. Polled: take() returns the writers
// discovered since the previous call.
class PublicationMonitor {
 public:
  explicit PublicationMonitor(Participant& participant);
  ~PublicationMonitor();
  PublicationMonitor(const PublicationMonitor&) = delete;
  PublicationMonitor& operator=(const PublicationMonitor&) = delete;
  std::vector<DiscoveredWriter> take();

 private:
  std::string participantName(const dds_guid_t& guid);
  dds_entity_t publications_ = 0;
  dds_entity_t participants_ = 0;
};

}  // namespace superodom::dds
