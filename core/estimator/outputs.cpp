#include "core/estimator/outputs.h"

#include "core/io/trajectory_io.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <system_error>

#include <sys/stat.h>

namespace superodom {

PluginProvenance pluginProvenance(const std::string& name, const std::string& id,
                                  const std::string& version, const std::string& abi,
                                  const std::filesystem::path& path) {
  PluginProvenance p;
  p.name = name;
  p.id = id;
  p.version = version;
  p.abi = abi;
  std::error_code ec;
  const std::filesystem::path abs = std::filesystem::weakly_canonical(path, ec);
  p.path = (ec ? path : abs).string();
  // POSIX stat: C++17 has no portable conversion of file_time_type to calendar time.
  struct stat st {};
  if (::stat(p.path.c_str(), &st) == 0) {
    p.size_bytes = static_cast<uint64_t>(st.st_size);
    std::tm utc{};
    const std::time_t mtime = st.st_mtime;
    char buf[32];
    if (gmtime_r(&mtime, &utc) && std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &utc))
      p.modified_utc = buf;
  }
  return p;
}

std::string tumLine(sod_time_ns t, const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), " %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", p.x(), p.y(), p.z(),
                q.x(), q.y(), q.z(), q.w());
  return formatNsAsSeconds(t) + buf;
}

namespace {

// One record of the keyframe pose file: t [ns], p_W [m], q_WB (x, y, z, w).
struct PoseRecord {
  int64_t t;
  double p[3], q[4];
};

}  // namespace

const std::vector<std::string>& OutputWriter::memberNames() {
  static const std::vector<std::string> names = {
      "trajectory.tum", "trajectory_sd.csv",  "keyframes.tum", "keyframes.csv",
      "map.pcd",        "trajectory_enu.tum", "report.json"};
  return names;
}

OutputWriter::OutputWriter(const std::string& directory, bool imu_rate_trajectory,
                           OutputSet::Log log)
    : set_(std::make_unique<OutputSet>(directory, memberNames(), std::move(log))) {
  if (imu_rate_trajectory) {
    trajectory_ = &set_->open("trajectory.tum");
    trajectory_sd_ = &set_->open("trajectory_sd.csv");
    sd_buffer_ =
        "# standard deviations of the IMU-rate state in trajectory.tum: position in W [m], "
        "rotation (right perturbation, in B) [rad], velocity in W [m/s]\n"
        "t,sd_px,sd_py,sd_pz,sd_rx,sd_ry,sd_rz,sd_vx,sd_vy,sd_vz\n";
  }
  kf_tum_ = &set_->open("keyframes.tum");
  kf_csv_ = &set_->open("keyframes.csv");
  kf_tum_buffer_ = "# keyframes: t[s] x y z qx qy qz qw (T_W_B, final smoothed estimate)\n";
  kf_csv_buffer_ =
      "# superodom keyframes v1. Frames: W world (z up), B body (IMU). Units: s, m, rad, m/s, "
      "m/s^2, rad/s.\n"
      "# sd_* are marginal standard deviations of the error state [dp_W, dtheta_B, dv_W, db_a, "
      "db_g]; cov_pose_ij is the 6x6 pose covariance (upper triangle, row-major) over "
      "[dp_W, dtheta_B].\n";
  kf_csv_buffer_ +=
      "t,px,py,pz,qx,qy,qz,qw,vx,vy,vz,bax,bay,baz,bgx,bgy,bgz,"
      "sd_px,sd_py,sd_pz,sd_rx,sd_ry,sd_rz,sd_vx,sd_vy,sd_vz,sd_bax,sd_bay,sd_baz,sd_bgx,sd_bgy,"
      "sd_bgz";
  for (int r = 0; r < 6; ++r)
    for (int c = r; c < 6; ++c)
      kf_csv_buffer_ += ",cov_pose_" + std::to_string(r) + std::to_string(c);
  kf_csv_buffer_ += "\n";
  // The poses again, binary, for trajectory_enu.tum (its alignment is known only at the end).
  // Anonymous (unlinked at once): nothing is left behind whatever ends the run.
  kf_poses_ = std::tmpfile();
  if (!kf_poses_)
    throw FileWriteError(std::string("cannot create a temporary file for the keyframe poses: ") +
                         std::strerror(errno));
}

OutputWriter::~OutputWriter() {
  if (kf_poses_) std::fclose(kf_poses_);
}

void OutputWriter::keyframe(const KeyframeRecord& k) {
  const NavState& x = k.state;
  kf_tum_buffer_ += tumLine(x.t, x.p_W, x.q_WB);
  std::string line = tumLine(x.t, x.p_W, x.q_WB);
  line.pop_back();
  std::replace(line.begin(), line.end(), ' ', ',');
  kf_csv_buffer_ += line;
  char buf[64];
  auto add = [&](double v) {
    std::snprintf(buf, sizeof(buf), ",%.9g", v);
    kf_csv_buffer_ += buf;
  };
  for (int i = 0; i < 3; ++i) add(x.v_W[i]);
  for (int i = 0; i < 3; ++i) add(x.b_a[i]);
  for (int i = 0; i < 3; ++i) add(x.b_g[i]);
  for (int i = 0; i < 15; ++i) add(std::sqrt(std::max(0.0, k.covariance(i, i))));
  for (int r = 0; r < 6; ++r)
    for (int c = r; c < 6; ++c) add(k.covariance(r, c));
  kf_csv_buffer_ += "\n";
  const PoseRecord rec{x.t,
                       {x.p_W.x(), x.p_W.y(), x.p_W.z()},
                       {x.q_WB.x(), x.q_WB.y(), x.q_WB.z(), x.q_WB.w()}};
  if (std::fwrite(&rec, sizeof(rec), 1, kf_poses_) != 1)
    throw FileWriteError(std::string("cannot write the keyframe pose file: ") +
                         std::strerror(errno));
  ++keyframes_;
  last_keyframe_ = x;
  if (kf_csv_buffer_.size() > (1u << 16)) {
    kf_tum_->write(kf_tum_buffer_);
    kf_csv_->write(kf_csv_buffer_);
    kf_tum_buffer_.clear();
    kf_csv_buffer_.clear();
  }
}

void OutputWriter::imuState(const NavState& x, const Matrix15d& covariance) {
  if (!trajectory_) return;
  buffer_ += tumLine(x.t, x.p_W, x.q_WB);
  char buf[48];
  sd_buffer_ += formatNsAsSeconds(x.t);
  for (int i = 0; i < 9; ++i) {
    std::snprintf(buf, sizeof(buf), ",%.6g", std::sqrt(std::max(0.0, covariance(i, i))));
    sd_buffer_ += buf;
  }
  sd_buffer_ += "\n";
  if (buffer_.size() > (1u << 16)) {
    trajectory_->write(buffer_);
    trajectory_sd_->write(sd_buffer_);
    buffer_.clear();
    sd_buffer_.clear();
  }
}

void OutputWriter::addFile(const std::string& name, std::string content) {
  extra_files_.emplace_back(name, std::move(content));
}

std::string OutputWriter::fileList() const {
  std::string s;
  for (const auto& f : set_->files()) s += (s.empty() ? "" : ",") + f;
  return s;
}

void OutputWriter::finish(const Estimator& est, const RunSummary& sum) {
  using nlohmann::json;
  // The keyframes are in (streamed by keyframe()); the remaining files, then the set.
  std::string enu;
  const auto align = est.enuAlignment();
  if (align) {
    enu = "# keyframes in the GNSS ENU frame E: T_E_B = T_E_W * T_W_B (yaw " +
          std::to_string(align->first) + " rad)\n";
    const Eigen::AngleAxisd yaw(align->first, Eigen::Vector3d::UnitZ());
    if (std::fflush(kf_poses_) != 0 || std::fseek(kf_poses_, 0, SEEK_SET) != 0)
      throw FileWriteError(std::string("cannot read back the keyframe pose file: ") +
                           std::strerror(errno));
    PoseRecord rec;
    for (uint64_t i = 0; i < keyframes_; ++i) {
      if (std::fread(&rec, sizeof(rec), 1, kf_poses_) != 1)
        throw FileWriteError("cannot read back the keyframe pose file: it is short");
      const Eigen::Vector3d p_W(rec.p[0], rec.p[1], rec.p[2]);
      const Eigen::Quaterniond q_WB(rec.q[3], rec.q[0], rec.q[1], rec.q[2]);
      const Eigen::Vector3d p = yaw * p_W + align->second;
      const Eigen::Quaterniond q = Eigen::Quaterniond(yaw) * q_WB;
      enu += tumLine(rec.t, p, q);
    }
  }

  json report;
  report["superodom_report_version"] = 1;
  report["deployment"] = sum.deployment;
  report["config"] = sum.config;
  report["mode"] = sum.mode;
  report["input"] = sum.input;
  report["input_duration_s"] = sum.input_duration_s;
  report["wall_time_s"] = sum.wall_time_s;
  report["real_time_factor"] = sum.wall_time_s > 0 ? sum.input_duration_s / sum.wall_time_s : 0.0;
  report["measurements"] = sum.measurements;
  report["imu_samples"] = sum.imu_samples;
  report["interrupted"] = sum.interrupted;
  if (sum.interrupted) {
    report["interrupted_by"] = sum.interrupted_by;
    report["input_time_reached_s"] = static_cast<double>(sum.input_time_reached) * 1e-9;
  }
  report["initialized"] = est.initialized();
  report["keyframes"] = keyframes_;
  json timing = json::object();
  for (const auto& [module, series] : est.timing()) {
    const TimingStats st = series.stats();
    timing[module] = {{"median", st.median}, {"p95", st.p95}, {"max", st.max}, {"count", st.count}};
  }
  report["timing_ms"] = timing;
  json factors = json::object();
  for (const auto& [name, c] : est.factorCounts()) {
    json rej = json::object();
    for (const auto& [reason, n] : c.rejected) rej[reason] = n;
    factors[name] = {{"submitted", c.submitted},
                     {"accepted", c.accepted},
                     {"rejected", c.rejectedTotal()},
                     {"rejected_by_reason", rej}};
    if (c.shared_discounted + c.shared_no_reference + c.shared_not_flagged > 0) {
      // Mean over the discounted factors of det(Omega_kept / Omega_submitted)^(1/6).
      const double kept = c.shared_discounted > 0
                              ? std::exp(c.shared_kept_logdet / (6.0 * c.shared_discounted))
                              : 1.0;
      factors[name]["shared_information"] = {{"discounted", c.shared_discounted},
                                             {"no_reference_chain", c.shared_no_reference},
                                             {"not_flagged", c.shared_not_flagged},
                                             {"kept_information_geomean", kept}};
    }
  }
  report["factors"] = factors;
  json events = json::array();
  for (const auto& e : est.healthEvents())
    events.push_back({{"t", static_cast<double>(e.t) * 1e-9},
                      {"module", e.module},
                      {"state", e.state},
                      {"reason", e.reason}});
  report["health_events"] = events;
  json plugins = json::array();
  for (const auto& p : sum.plugins) {
    plugins.push_back({{"name", p.name},
                       {"id", p.id},
                       {"version", p.version},
                       {"abi", p.abi},
                       {"path", p.path},
                       {"size_bytes", p.size_bytes},
                       {"modified_utc", p.modified_utc}});
  }
  report["plugins"] = plugins;
  if (sum.core) {
    json skipped = json::object();
    for (const auto& [plugin, n] : sum.core->skipped_behind) skipped[plugin] = n;
    report["core"] = {{"steps", sum.core->steps},
                      {"merged_steps", sum.core->merged_steps},
                      {"max_lag_s", sum.core->max_lag_s},
                      {"skipped_behind", skipped}};
  }
  const SourceStats& ss = sum.source_stats;
  json streams = json::object();
  for (const auto& [name, st] : ss.streams) {
    json by_reason = json::object();
    for (const auto& [reason, n] : st.dropped) by_reason[reason] = n;
    streams[name] = {{"read", st.read},
                     {"delivered", st.delivered},
                     {"dropped", st.droppedTotal()},
                     {"dropped_by_reason", by_reason}};
  }
  report["source"] = {{"delivered", ss.delivered},
                      {"reordered", ss.reordered},
                      {"dropped_out_of_order", ss.dropped_out_of_order},
                      {"malformed", ss.malformed},
                      {"unpaired_stereo", ss.unpaired_stereo},
                      {"dropped_time_jump", ss.dropped_time_jump},
                      {"time_resets", ss.time_resets},
                      {"streams", streams},
                      {"events", ss.events}};
  if (last_keyframe_) {
    const NavState& x = *last_keyframe_;
    report["final_state"] = {{"t", static_cast<double>(x.t) * 1e-9},
                             {"p_W", {x.p_W.x(), x.p_W.y(), x.p_W.z()}},
                             {"q_WB_xyzw", {x.q_WB.x(), x.q_WB.y(), x.q_WB.z(), x.q_WB.w()}},
                             {"v_W", {x.v_W.x(), x.v_W.y(), x.v_W.z()}},
                             {"b_a", {x.b_a.x(), x.b_a.y(), x.b_a.z()}},
                             {"b_g", {x.b_g.x(), x.b_g.y(), x.b_g.z()}}};
  }
  if (align)
    report["enu_alignment"] = {
        {"yaw_rad", align->first},
        {"t_E_W", {align->second.x(), align->second.y(), align->second.z()}}};

  if (!sum.extra_report_json.empty()) {
    const json extra = json::parse(sum.extra_report_json);
    if (!extra.is_object()) throw FileWriteError("report.json: the extra report is not an object");
    for (const auto& [key, value] : extra.items()) {
      if (report.contains(key))
        throw FileWriteError("report.json: the extra report's key '" + key +
                             "' collides with the report's own");
      report[key] = value;
    }
  }

  // Every file into the partial directory, then the set is published, report.json last.
  if (trajectory_) {
    trajectory_->write(buffer_);
    buffer_.clear();
    trajectory_sd_->write(sd_buffer_);
    sd_buffer_.clear();
  }
  kf_tum_->write(kf_tum_buffer_);
  kf_tum_buffer_.clear();
  kf_csv_->write(kf_csv_buffer_);
  kf_csv_buffer_.clear();
  if (align) set_->add("trajectory_enu.tum", enu);
  for (const auto& [name, content] : extra_files_) set_->add(name, content);
  extra_files_.clear();
  set_->add("report.json", report.dump(2) + "\n");
  set_->commit("report.json");
}

}  // namespace superodom
