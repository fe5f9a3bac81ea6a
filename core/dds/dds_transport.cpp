#include "core/dds/dds_transport.h"

#include <dds/ddsc/dds_public_qos.h>

#include <cctype>
#include <map>
#include <mutex>

namespace superodom::dds {
namespace {

std::string ddsError(const std::string& what, dds_return_t rc) {
  return what + ": " + dds_strretcode(rc);
}

// The ROS 2 QoS as DDS QoS. XCDR1 is the only data representation offered and accepted: it is
// what rmw_cyclonedds_cpp writes and the only one it reads.
dds_qos_t* makeQos(const QosProfile& p) {
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q,
                       p.reliability == QosProfile::Reliability::kReliable
                           ? DDS_RELIABILITY_RELIABLE
                           : DDS_RELIABILITY_BEST_EFFORT,
                       DDS_MSECS(100));
  dds_qset_durability(q, p.durability == QosProfile::Durability::kTransientLocal
                             ? DDS_DURABILITY_TRANSIENT_LOCAL
                             : DDS_DURABILITY_VOLATILE);
  dds_qset_history(q, DDS_HISTORY_KEEP_LAST, p.depth > 0 ? p.depth : 1);
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(q, 1, &xcdr1);
  return q;
}

// One DDS domain entity per domain id and process: Cyclone refuses a second
// dds_create_domain for an id, and deleting the domain entity deletes every participant in it.
// Participants of one process in one domain therefore share a reference-counted entity (and
// must agree on the interface).
struct DomainRegistry {
  struct Entry {
    dds_entity_t entity;
    std::string network_interface;
    int users;
  };
  std::mutex mu;
  std::map<uint32_t, Entry> domains;

  static DomainRegistry& instance() {
    static DomainRegistry r;
    return r;
  }

  void acquire(uint32_t id, const std::string& network_interface) {
    std::lock_guard<std::mutex> l(mu);
    auto it = domains.find(id);
    if (it != domains.end()) {
      if (it->second.network_interface != network_interface) {
        throw Error("DDS domain " + std::to_string(id) + " is already in use in this process on " +
                    "interface " + it->second.network_interface + ", not " + network_interface);
      }
      ++it->second.users;
      return;
    }
    const std::string config =
        "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"" + network_interface +
        "\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>";
    const dds_entity_t d = dds_create_domain(id, config.c_str());
    if (d < 0) {
      throw Error(
          ddsError("DDS domain " + std::to_string(id) + " on interface " + network_interface, d));
    }
    domains[id] = {d, network_interface, 1};
  }

  void release(uint32_t id) {
    std::lock_guard<std::mutex> l(mu);
    auto it = domains.find(id);
    if (it == domains.end()) return;
    if (--it->second.users == 0) {
      dds_delete(it->second.entity);
      domains.erase(it);
    }
  }
};

struct QosGuard {
  dds_qos_t* q;
  ~QosGuard() { dds_delete_qos(q); }
};

dds_entity_t makeTopic(Participant& p, const dds_topic_descriptor_t* type,
                       const std::string& name) {
  const dds_entity_t t = dds_create_topic(p.handle(), type, name.c_str(), nullptr, nullptr);
  if (t < 0) throw Error(ddsError("DDS topic " + name + " (" + type->m_typename + ")", t));
  return t;
}

}  // namespace

std::string ros2TopicName(const std::string& ros_topic) {
  if (ros_topic.empty() || ros_topic == "/") throw Error("empty ROS 2 topic name");
  for (char c : ros_topic) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/')) {
      throw Error("ROS 2 topic name '" + ros_topic + "': character '" + std::string(1, c) +
                  "' is not allowed (letters, digits, '_' and '/')");
    }
  }
  if (ros_topic.find("//") != std::string::npos || ros_topic.back() == '/') {
    throw Error("ROS 2 topic name '" + ros_topic + "' has an empty token");
  }
  if (std::isdigit(static_cast<unsigned char>(ros_topic[ros_topic[0] == '/' ? 1 : 0]))) {
    throw Error("ROS 2 topic name '" + ros_topic + "' starts with a digit");
  }
  return "rt" + (ros_topic[0] == '/' ? ros_topic : "/" + ros_topic);
}

Participant::Participant(uint32_t domain_id, const std::string& network_interface)
    : domain_id_(domain_id) {
  if (domain_id > 232) throw Error("DDS domain id " + std::to_string(domain_id) + " is above 232");
  for (char c : network_interface) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) {
      throw Error("network interface name '" + network_interface + "' is not a plain name");
    }
  }
  DomainRegistry::instance().acquire(domain_id, network_interface);
  participant_ = dds_create_participant(domain_id, nullptr, nullptr);
  if (participant_ < 0) {
    const dds_return_t rc = participant_;
    DomainRegistry::instance().release(domain_id);
    throw Error(ddsError("DDS participant in domain " + std::to_string(domain_id), rc));
  }
}

Participant::~Participant() {
  if (participant_ > 0) dds_delete(participant_);
  DomainRegistry::instance().release(domain_id_);
}

Writer::Writer(Participant& participant, const dds_topic_descriptor_t* type,
               const std::string& ros_topic, const QosProfile& qos)
    : topic_(ros_topic) {
  topic_entity_ = makeTopic(participant, type, ros2TopicName(ros_topic));
  QosGuard q{makeQos(qos)};
  writer_ = dds_create_writer(participant.handle(), topic_entity_, q.q, nullptr);
  if (writer_ < 0) throw Error(ddsError("DDS writer on " + ros_topic, writer_));
}

Writer::~Writer() {
  if (writer_ > 0) dds_delete(writer_);
  if (topic_entity_ > 0) dds_delete(topic_entity_);
}

bool Writer::write(const void* sample) {
  if (dds_write(writer_, sample) == DDS_RETCODE_OK) return true;
  ++failures_;
  return false;
}

uint32_t Writer::matchedReaders() const {
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(writer_, &st) != DDS_RETCODE_OK) return 0;
  return st.current_count;
}

Reader::Reader(Participant& participant, const dds_topic_descriptor_t* type,
               const std::string& ros_topic, const QosProfile& qos, Callback on_sample)
    : topic_(ros_topic), type_(type), on_sample_(std::move(on_sample)) {
  topic_entity_ = makeTopic(participant, type, ros2TopicName(ros_topic));
  QosGuard q{makeQos(qos)};
  dds_listener_t* l = dds_create_listener(this);
  dds_lset_data_available(l, &Reader::onDataAvailable);
  reader_ = dds_create_reader(participant.handle(), topic_entity_, q.q, l);
  dds_delete_listener(l);
  if (reader_ < 0) throw Error(ddsError("DDS reader on " + ros_topic, reader_));
}

Reader::~Reader() {
  // Deleting the reader waits for a listener callback that is running to return.
  if (reader_ > 0) dds_delete(reader_);
  if (topic_entity_ > 0) dds_delete(topic_entity_);
}

void Reader::onDataAvailable(dds_entity_t, void* self) { static_cast<Reader*>(self)->drain(); }

void Reader::drain() {
  constexpr int kBatch = 16;
  void* samples[kBatch];
  dds_sample_info_t infos[kBatch];
  for (;;) {
    for (void*& s : samples) s = nullptr;  // loaned buffers
    const dds_return_t n = dds_take(reader_, samples, infos, kBatch, kBatch);
    if (n <= 0) return;
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      // The callback runs on a Cyclone thread, inside C code: an exception must stop here.
      try {
        on_sample_(samples[i], infos[i]);
      } catch (...) {
        ++callback_failures_;
      }
    }
    dds_return_loan(reader_, samples, n);
    if (n < kBatch) return;
  }
}

uint32_t Reader::matchedWriters() const {
  dds_subscription_matched_status_t st{};
  if (dds_get_subscription_matched_status(reader_, &st) != DDS_RETCODE_OK) return 0;
  return st.current_count;
}

uint64_t Reader::samplesLost() const {
  dds_sample_lost_status_t st{};
  if (dds_get_sample_lost_status(reader_, &st) != DDS_RETCODE_OK) return 0;
  return st.total_count;
}

std::string ros2TypeName(const std::string& dds) {
  // <package>::msg::dds_::<Type>_ (also srv/action: any middle module)
  const size_t dds_pos = dds.find("::dds_::");
  if (dds_pos == std::string::npos || dds.size() < dds_pos + 9 || dds.back() != '_') return dds;
  std::string head = dds.substr(0, dds_pos);
  for (size_t p = head.find("::"); p != std::string::npos; p = head.find("::", p + 1))
    head.replace(p, 2, "/");
  return head + "/" + dds.substr(dds_pos + 8, dds.size() - dds_pos - 9);
}

namespace {
QosProfile profileOf(const dds_qos_t* q) {
  QosProfile p;
  dds_reliability_kind_t rel;
  dds_duration_t blocking;
  if (q && dds_qget_reliability(q, &rel, &blocking))
    p.reliability = rel == DDS_RELIABILITY_RELIABLE ? QosProfile::Reliability::kReliable
                                                    : QosProfile::Reliability::kBestEffort;
  dds_durability_kind_t dur;
  if (q && dds_qget_durability(q, &dur))
    p.durability = dur == DDS_DURABILITY_VOLATILE ? QosProfile::Durability::kVolatile
                                                  : QosProfile::Durability::kTransientLocal;
  dds_history_kind_t hist;
  int32_t depth = 0;
  if (q && dds_qget_history(q, &hist, &depth)) p.depth = hist == DDS_HISTORY_KEEP_ALL ? 0 : depth;
  return p;
}

std::string hexGuid(const dds_guid_t& g) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  for (int i = 0; i < 12; ++i) {  // the GUID prefix names the participant
    s += digits[g.v[i] >> 4];
    s += digits[g.v[i] & 15];
  }
  return s;
}
}  // namespace

PublicationMonitor::PublicationMonitor(Participant& participant) {
  publications_ =
      dds_create_reader(participant.handle(), DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr);
  if (publications_ < 0) throw Error(ddsError("DDS DCPSPublication reader", publications_));
  participants_ =
      dds_create_reader(participant.handle(), DDS_BUILTIN_TOPIC_DCPSPARTICIPANT, nullptr, nullptr);
  if (participants_ < 0) {
    dds_delete(publications_);
    throw Error(ddsError("DDS DCPSParticipant reader", participants_));
  }
}

PublicationMonitor::~PublicationMonitor() {
  if (participants_ > 0) dds_delete(participants_);
  if (publications_ > 0) dds_delete(publications_);
}

// Cyclone announces each participant's process name, id and host as QoS properties.
std::string PublicationMonitor::participantName(const dds_guid_t& guid) {
  const std::string key = hexGuid(guid);
  constexpr int kMax = 256;
  void* samples[kMax];
  dds_sample_info_t infos[kMax];
  std::string name;
  for (void*& p : samples) p = nullptr;
  const dds_return_t n = dds_read(participants_, samples, infos, kMax, kMax);
  for (int i = 0; i < n; ++i) {
    if (!infos[i].valid_data) continue;
    const auto* p = static_cast<const dds_builtintopic_participant_t*>(samples[i]);
    if (hexGuid(p->key) != key) continue;
    char* process = nullptr;
    char* pid = nullptr;
    char* host = nullptr;
    if (dds_qget_prop(p->qos, "__ProcessName", &process) && dds_qget_prop(p->qos, "__Pid", &pid) &&
        dds_qget_prop(p->qos, "__Hostname", &host))
      name = std::string(process) + " (pid " + pid + ") on " + host;
    dds_free(process);
    dds_free(pid);
    dds_free(host);
  }
  if (n > 0) dds_return_loan(participants_, samples, n);
  return name.empty() ? "DDS participant " + key : name;
}

std::vector<DiscoveredWriter> PublicationMonitor::take() {
  std::vector<DiscoveredWriter> out;
  for (;;) {
    constexpr int kBatch = 16;
    void* samples[kBatch];
    dds_sample_info_t infos[kBatch];
    for (void*& p : samples) p = nullptr;
    const dds_return_t n = dds_take(publications_, samples, infos, kBatch, kBatch);
    if (n <= 0) break;
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data || infos[i].instance_state != DDS_IST_ALIVE) continue;
      const auto* e = static_cast<const dds_builtintopic_endpoint_t*>(samples[i]);
      DiscoveredWriter w;
      w.topic = e->topic_name ? e->topic_name : "";
      w.type = e->type_name ? e->type_name : "";
      w.qos = profileOf(e->qos);
      w.publisher = participantName(e->participant_key);
      out.push_back(std::move(w));
    }
    dds_return_loan(publications_, samples, n);
    if (n < kBatch) break;
  }
  return out;
}

}  // namespace superodom::dds
