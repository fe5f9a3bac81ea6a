#include "core/sweep/sweep_spec.h"

#include "core/config/deployment.h"
#include "core/config/deployment_io.h"
#include "core/config/json_document.h"
#include "core/config/text_file.h"
#include "core/sim/simulator.h"

#include <superodom/json_params.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#ifndef SUPERODOM_VERSION
#define SUPERODOM_VERSION "unknown"
#endif

namespace superodom::sweep {

namespace fs = std::filesystem;
using json_params::ParamError;
using json_params::Reader;
using nlohmann::json;

namespace {

// Revision of the simulator's output for given options. Bump it whenever a change to core/sim
// makes the same options give different bytes, so that cached bags of older revisions are not
// reused.
constexpr int kSimulatorRevision = 1;

std::string resolve(const std::string& p, const fs::path& base) {
  fs::path path(p);
  if (path.is_absolute()) return path.lexically_normal().string();
  return fs::absolute(base / path).lexically_normal().string();
}

// Names end up in directory names and CSV cells.
void checkName(const std::string& name, const std::string& path) {
  const bool ok =
      !name.empty() && name[0] != '.' && std::all_of(name.begin(), name.end(), [](char c) {
        return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
               c == '_' || c == '-' || c == '.';
      });
  if (!ok) {
    throw ParamError(path, "invalid name " + json(name).dump() +
                               " (use letters, digits, '_', '-', '.'; not starting with '.')");
  }
}

std::string kindOf(const json& v) {
  if (v.is_boolean()) return "a boolean";
  if (v.is_number_integer() || v.is_number_unsigned()) return "an integer";
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_array()) return "an array";
  if (v.is_object()) return "an object";
  return "null";
}

// An integer may replace an integer, any number a fraction; otherwise the JSON types must agree.
bool sameKind(const json& existing, const json& value) {
  if (existing.is_number_float()) return value.is_number();
  if (existing.is_number()) return value.is_number_integer() || value.is_number_unsigned();
  return existing.type() == value.type();
}

DeploymentEntry readDeployment(const json& entry, const std::string& path, const fs::path& base) {
  DeploymentEntry d;
  std::string file;
  if (entry.is_string()) {
    file = entry.get<std::string>();
  } else if (entry.is_object()) {
    Reader r(entry, path);
    file = r.require<std::string>("path");
    d.name = r.get<std::string>("name", "");
    r.finish();
  } else {
    throw ParamError(path, "expected a deployment file path or {\"name\", \"path\"}, got " +
                               json_params::detail::describeValue(entry));
  }
  const std::string file_path = entry.is_object() ? path + "/path" : path;
  if (file.empty()) throw ParamError(file_path, "expected a non-empty path");
  d.path = resolve(file, base);
  if (!fs::is_regular_file(d.path)) {
    throw ParamError(file_path, "deployment file '" + d.path + "' does not exist");
  }
  if (d.name.empty()) d.name = fs::path(d.path).stem().string();
  checkName(d.name, entry.is_object() ? path + "/name" : path);
  Deployment dep;
  try {
    dep = loadDeployment(d.path);
  } catch (const std::exception& e) {
    throw ParamError(file_path, std::string("invalid deployment: ") + e.what());
  }
  d.source_type = dep.source.type;
  d.resolved = json::parse(deploymentToJson(dep));
  return d;
}

SimulatedSensors readSensors(Reader r, SimulatedSensors s) {
  s.lidar = r.get<bool>("lidar", s.lidar);
  s.camera = r.get<bool>("camera", s.camera);
  s.wheel = r.get<bool>("wheel", s.wheel);
  s.gnss = r.get<bool>("gnss", s.gnss);
  r.finish();
  return s;
}

InputEntry readInput(Reader r, const fs::path& base, const std::vector<uint64_t>& default_seeds,
                     double default_duration, const SimulatedSensors& default_sensors) {
  InputEntry in;
  in.type = r.oneOf("type", {"simulate", "bag", "euroc"});
  in.name = r.get<std::string>("name", "");
  if (in.type == "simulate") {
    const auto names = sim::scenarioNames();
    in.scenario = r.oneOf("scenario", names);
    in.motion = r.oneOf("motion", {"", "walk", "uav"}, std::string());
    in.duration_s = r.get<double>("duration_s", default_duration, json_params::Range{0.0, 3600.0});
    in.seeds = r.has("seeds") ? r.require<std::vector<uint64_t>>("seeds") : default_seeds;
    if (in.seeds.empty()) {
      throw ParamError(r.pathOf("seeds"),
                       "no seeds for a simulated input (give \"seeds\" here or at the top level)");
    }
    std::set<uint64_t> unique(in.seeds.begin(), in.seeds.end());
    if (unique.size() != in.seeds.size()) throw ParamError(r.pathOf("seeds"), "repeated seed");
    in.sensors = readSensors(r.object("sensors"), default_sensors);
    if (in.name.empty()) in.name = in.scenario;
  } else {
    const std::string p = r.require<std::string>("path");
    if (p.empty()) throw ParamError(r.pathOf("path"), "expected a non-empty path");
    in.path = resolve(p, base);
    if (in.type == "bag" && !fs::is_regular_file(in.path)) {
      throw ParamError(r.pathOf("path"), "bag '" + in.path + "' does not exist");
    }
    if (in.type == "euroc" && !fs::is_directory(in.path)) {
      throw ParamError(r.pathOf("path"), "EuRoC folder '" + in.path + "' does not exist");
    }
    if (r.has("ground_truth")) {
      const std::string g = r.require<std::string>("ground_truth");
      in.ground_truth = resolve(g, base);
      if (!fs::is_regular_file(in.ground_truth)) {
        throw ParamError(r.pathOf("ground_truth"),
                         "ground truth '" + in.ground_truth + "' does not exist");
      }
    } else if (in.type == "euroc") {
      // The ASL layout's own ground truth, in mav0 or its parent.
      for (const char* sub :
           {"state_groundtruth_estimate0/data.csv", "mav0/state_groundtruth_estimate0/data.csv"}) {
        if (fs::is_regular_file(fs::path(in.path) / sub)) {
          in.ground_truth = (fs::path(in.path) / sub).lexically_normal().string();
          break;
        }
      }
    }
    const bool csv = in.ground_truth.size() > 4 &&
                     in.ground_truth.compare(in.ground_truth.size() - 4, 4, ".csv") == 0;
    in.gt_format = r.oneOf("ground_truth_format", {"tum", "euroc"}, csv ? "euroc" : "tum");
    if (in.name.empty()) {
      const fs::path pp(in.path);
      in.name = in.type == "bag"          ? pp.stem().string()
                : pp.filename() == "mav0" ? pp.parent_path().filename().string()
                                          : pp.filename().string();
    }
  }
  checkName(in.name, r.pathOf("name"));
  r.finish();
  return in;
}

OverrideAxis readOverride(const std::string& pointer, const json& spec, const std::string& path) {
  OverrideAxis a;
  a.pointer = pointer;
  const json* values = &spec;
  std::string values_path = path;
  if (spec.is_object()) {
    Reader r(spec, path);
    values = r.raw("values");
    values_path = r.pathOf("values");
    if (values == nullptr) throw ParamError(values_path, "required field is missing");
    a.create = r.get<bool>("create", false);
    r.finish();
  }
  if (!values->is_array()) {
    throw ParamError(values_path, "expected an array of values, got " +
                                      json_params::detail::describeValue(*values));
  }
  if (values->empty()) throw ParamError(values_path, "empty list of values (empty grid)");
  for (const auto& v : *values) a.values.push_back(v);
  try {
    (void)json::json_pointer(pointer);
  } catch (const json::exception& e) {
    throw ParamError(path, "invalid JSON pointer: " + json_params::exceptionDetail(e));
  }
  if (pointer.empty()) throw ParamError(path, "the empty pointer would replace the deployment");
  return a;
}

std::string dumpNumberForId(const json& v) {
  std::string s = v.is_string() ? v.get<std::string>() : v.dump();
  std::string out;
  for (char c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-' || c == '.';
    out += ok ? c : '_';
  }
  return out.substr(0, 24);
}

}  // namespace

const std::vector<std::string>& metricGroupNames() {
  static const std::vector<std::string> names = {"ate", "rpe", "real_time_factor", "timing",
                                                 "factors"};
  return names;
}

std::string simulatorVersion() {
  return std::string(SUPERODOM_VERSION) + "-sim" + std::to_string(kSimulatorRevision);
}

std::string fnv1aHex(const std::string& text) {
  uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a 64-bit offset basis
  for (unsigned char c : text) {
    h ^= c;
    h *= 0x100000001b3ull;  // FNV 64-bit prime
  }
  char b[17];
  std::snprintf(b, sizeof(b), "%016llx", static_cast<unsigned long long>(h));
  return b;
}

void applyOverride(json& deployment, const OverrideAxis& axis, const json& value) {
  const json::json_pointer ptr(axis.pointer);
  if (!deployment.contains(ptr)) {
    const json::json_pointer parent = ptr.parent_pointer();
    if (axis.create && deployment.contains(parent) && deployment.at(parent).is_object()) {
      deployment[ptr] = value;
      return;
    }
    throw SweepError(axis.pointer +
                     ": does not exist in the deployment (the resolved deployment of `superodom "
                     "validate --print`; a plugin parameter left at its default can be added "
                     "with {\"values\": [...], \"create\": true})");
  }
  json& target = deployment.at(ptr);
  if (!axis.create && !sameKind(target, value)) {
    throw SweepError(axis.pointer + ": the override " + value.dump() + " is " + kindOf(value) +
                     " but the deployment holds " + kindOf(target) + " (" + target.dump() + ")");
  }
  target = value;
}

SweepSpec loadSweepSpec(const std::string& path) {
  SweepSpec s;
  s.file = fs::absolute(path).lexically_normal().string();
  std::string text;
  try {
    text = readConfigFile(path, "sweep file");
  } catch (const TextFileError& e) {
    throw SweepError(e.what());
  }
  const fs::path base = fs::path(s.file).parent_path();
  try {
    json doc = parseJsonDocument(text);
    substituteVariables(doc);
    Reader r(doc);
    s.name = r.get<std::string>("name", fs::path(s.file).stem().string());
    checkName(s.name, r.pathOf("name"));

    const json* deps = r.raw("deployments");
    if (deps == nullptr) throw ParamError("/deployments", "required field is missing");
    if (!deps->is_array() || deps->empty()) {
      throw ParamError("/deployments", "expected a non-empty array of deployment files");
    }
    std::set<std::string> names;
    for (size_t i = 0; i < deps->size(); ++i) {
      const std::string p = json_params::detail::join("/deployments", i);
      s.deployments.push_back(readDeployment((*deps)[i], p, base));
      if (!names.insert(s.deployments.back().name).second) {
        throw ParamError(p, "deployment name '" + s.deployments.back().name +
                                "' is used twice (give one a \"name\")");
      }
    }

    const auto seeds = r.get<std::vector<uint64_t>>("seeds", {});
    const double duration = r.get<double>("duration_s", 0.0, json_params::Range{0.0, 3600.0});
    const SimulatedSensors sensors = readSensors(r.object("sensors"), SimulatedSensors{});
    auto inputs = r.objects("inputs");
    if (inputs.empty()) throw ParamError("/inputs", "required: a non-empty array of inputs");
    names.clear();
    for (auto& ir : inputs) {
      s.inputs.push_back(readInput(ir, base, seeds, duration, sensors));
      if (!names.insert(s.inputs.back().name).second) {
        throw ParamError(ir.path(), "input name '" + s.inputs.back().name +
                                        "' is used twice (give one a \"name\")");
      }
    }

    if (const json* ov = r.raw("overrides")) {
      if (!ov->is_object()) {
        throw ParamError("/overrides", "expected an object {\"/json/pointer\": [values...]}");
      }
      for (auto it = ov->begin(); it != ov->end(); ++it) {
        if (Reader::isComment(it.key())) continue;
        s.overrides.push_back(
            readOverride(it.key(), it.value(), json_params::detail::join("/overrides", it.key())));
      }
    }

    const auto metrics = r.get<std::vector<std::string>>("metrics", metricGroupNames());
    if (metrics.empty()) throw ParamError("/metrics", "no metrics (omit the key for all)");
    for (size_t i = 0; i < metrics.size(); ++i) {
      const auto& all = metricGroupNames();
      if (std::find(all.begin(), all.end(), metrics[i]) == all.end()) {
        std::string problem = "unknown metric group '" + metrics[i] + "' (expected one of " +
                              json_params::detail::quotedList(all) + ")";
        throw ParamError(json_params::detail::join("/metrics", i), problem);
      }
    }
    for (const auto& m : metricGroupNames()) {
      if (std::find(metrics.begin(), metrics.end(), m) != metrics.end()) s.metrics.push_back(m);
    }

    Reader e = r.object("eval");
    s.eval.align = e.oneOf("align", {"se3", "sim3", "posyaw", "none"}, std::string("se3"));
    s.eval.rpe_delta = e.get<double>("rpe_delta", 1.0, json_params::Range{0.0, 1e9, true});
    s.eval.rpe_unit = e.oneOf("rpe_unit", {"m", "frames"}, std::string("m"));
    s.eval.max_time_diff = e.get<double>("max_time_diff", 0.01, json_params::Range{0.0, 10.0});
    e.finish();

    if (r.has("bag_cache")) s.bag_cache = resolve(r.require<std::string>("bag_cache"), base);
    s.keep_bags = r.get<bool>("keep_bags", true);
    r.finish();

    // Every override must fit every deployment, and each overridden deployment must still be a
    // valid deployment: checked here on each axis value, before anything runs.
    for (size_t a = 0; a < s.overrides.size(); ++a) {
      const std::string op = json_params::detail::join("/overrides", s.overrides[a].pointer);
      for (const auto& d : s.deployments) {
        for (const auto& v : s.overrides[a].values) {
          json doc = d.resolved;
          try {
            applyOverride(doc, s.overrides[a], v);
            parseDeployment(doc.dump(), d.path, fs::path(d.path).parent_path().string());
          } catch (const std::exception& ex) {
            throw ParamError(op, "deployment '" + d.name + "' (" + d.path + "): " + ex.what());
          }
        }
      }
    }
    // Ground truth is needed for the trajectory metrics.
    const bool need_gt = std::find(s.metrics.begin(), s.metrics.end(), "ate") != s.metrics.end() ||
                         std::find(s.metrics.begin(), s.metrics.end(), "rpe") != s.metrics.end();
    for (size_t i = 0; i < s.inputs.size(); ++i) {
      if (need_gt && s.inputs[i].type != "simulate" && s.inputs[i].ground_truth.empty()) {
        throw ParamError(json_params::detail::join("/inputs", i) + "/ground_truth",
                         "required for the ate/rpe metrics (or leave them out of \"metrics\")");
      }
    }
  } catch (const ParamError& e) {
    throw SweepError(s.file + ": " + e.what());
  } catch (const JsonSyntaxError& e) {
    throw SweepError(s.file + ": " + e.what());
  }
  return s;
}

std::vector<Job> expandGrid(const SweepSpec& spec, const std::string& bag_cache) {
  // Override combinations in odometer order (the last axis fastest).
  std::vector<std::vector<size_t>> combos(1);
  for (const auto& axis : spec.overrides) {
    std::vector<std::vector<size_t>> next;
    for (const auto& c : combos) {
      for (size_t k = 0; k < axis.values.size(); ++k) {
        next.push_back(c);
        next.back().push_back(k);
      }
    }
    combos = std::move(next);
  }
  for (const auto& d : spec.deployments) {
    for (size_t i = 0; i < spec.inputs.size(); ++i) {
      const auto& in = spec.inputs[i];
      const std::string want = in.type == "euroc" ? "euroc" : "rosbag";
      if (d.source_type != want) {
        throw SweepError(spec.file + ": " + json_params::detail::join("/inputs", i) + ": input '" +
                         in.name + "' is " + (in.type == "euroc" ? "a EuRoC folder" : "a bag") +
                         " but deployment '" + d.name + "' reads a " + d.source_type + " source");
      }
    }
  }

  std::vector<Job> jobs;
  size_t max_seeds = 1;
  for (const auto& in : spec.inputs) max_seeds = std::max(max_seeds, in.seeds.size());
  for (size_t si = 0; si < max_seeds; ++si) {
    for (const auto& in : spec.inputs) {
      if (in.type == "simulate" ? si >= in.seeds.size() : si > 0) continue;
      for (const auto& d : spec.deployments) {
        for (const auto& combo : combos) {
          Job j;
          j.deployment = d.name;
          j.input = in.name;
          j.input_type = in.type;
          json doc = d.resolved;
          std::string ov_id;
          for (size_t a = 0; a < combo.size(); ++a) {
            const json& v = spec.overrides[a].values[combo[a]];
            j.override_values.push_back(v);
            applyOverride(doc, spec.overrides[a], v);
            ov_id += (a ? "_" : "") + dumpNumberForId(v);
          }
          j.deployment_json = doc.dump(2);
          j.id = d.name + "." + in.name;
          if (in.type == "simulate") {
            j.seed = in.seeds[si];
            j.id += ".s" + std::to_string(*j.seed);
            j.simulate = {{"scenario", in.scenario},
                          {"seed", *j.seed},
                          {"duration_s", in.duration_s},
                          {"motion", in.motion},
                          {"sensors",
                           {{"lidar", in.sensors.lidar},
                            {"camera", in.sensors.camera},
                            {"wheel", in.sensors.wheel},
                            {"gnss", in.sensors.gnss}}},
                          {"simulator", simulatorVersion()}};
            j.bag_key = fnv1aHex(j.simulate.dump());
            const std::string stem = in.scenario + "_s" + std::to_string(*j.seed) + "_" + j.bag_key;
            j.input_path = (fs::path(bag_cache) / (stem + ".bag")).string();
            j.ground_truth = (fs::path(bag_cache) / (stem + "_gt.tum")).string();
            j.gt_format = "tum";
          } else {
            j.input_path = in.path;
            j.ground_truth = in.ground_truth;
            j.gt_format = in.gt_format;
          }
          if (!ov_id.empty()) {
            // The values make the id readable; the hash of the combination keeps it unique.
            j.id += ".o" + ov_id + "-" + fnv1aHex(json(j.override_values).dump()).substr(0, 6);
          }
          jobs.push_back(std::move(j));
        }
      }
    }
  }
  if (jobs.empty()) throw SweepError(spec.file + ": the grid is empty (no jobs)");
  std::set<std::string> ids;
  for (size_t k = 0; k < jobs.size(); ++k) {
    jobs[k].index = k;
    if (!ids.insert(jobs[k].id).second) {
      throw SweepError(spec.file + ": two jobs would share the directory '" + jobs[k].id +
                       "' (two override values print alike)");
    }
    // A bag input's identity includes its size and modification time: a re-recorded file
    // reruns its jobs.
    json input_id = {{"type", jobs[k].input_type}, {"path", jobs[k].input_path}};
    if (jobs[k].input_type == "simulate") {
      input_id = {{"type", "simulate"}, {"simulate", jobs[k].simulate}};
    } else if (jobs[k].input_type == "bag") {
      std::error_code ec;
      input_id["size"] = fs::file_size(jobs[k].input_path, ec);
      input_id["mtime"] = static_cast<int64_t>(
          fs::last_write_time(jobs[k].input_path, ec).time_since_epoch().count());
    }
    const json def = {
        {"deployment", jobs[k].deployment_json},
        {"input", input_id},
        {"ground_truth", jobs[k].input_type == "simulate" ? std::string() : jobs[k].ground_truth},
        {"gt_format", jobs[k].gt_format},
        {"eval",
         {{"align", spec.eval.align},
          {"rpe_delta", spec.eval.rpe_delta},
          {"rpe_unit", spec.eval.rpe_unit},
          {"max_time_diff", spec.eval.max_time_diff}}},
        {"metrics", spec.metrics}};
    jobs[k].hash = fnv1aHex(def.dump());
  }
  return jobs;
}

}  // namespace superodom::sweep
