// The sweep file (docs/sweep.md): deployments x inputs x seeds x parameter overrides, and the
// grid of jobs it expands into. Everything that can be checked without running anything is
// checked here, with the JSON pointer of the offending key: unknown deployment files, missing
// inputs, override pointers that do not exist in a deployment or change a value's type, an
// empty grid.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom::sweep {

// "<sweep file>: <json pointer>: <problem>" (or "<sweep file>: <problem>").
class SweepError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct DeploymentEntry {
  std::string name;         // unique; default: the file's stem
  std::string path;         // absolute
  std::string source_type;  // "rosbag" | "euroc"
  // The resolved deployment (superodom validate --print): defaults filled in, variables
  // substituted, paths absolute. Overrides apply to this document.
  nlohmann::json resolved;
};

// What `superodom simulate` is given for a scenario input (seed and duration come from the job).
struct SimulatedSensors {
  bool lidar = true, camera = true, wheel = true, gnss = true;
};

struct InputEntry {
  std::string name;  // unique; default: the scenario, the bag's stem or the EuRoC folder
  std::string type;  // "simulate" | "bag" | "euroc"
  // simulate
  std::string scenario, motion;
  double duration_s = 0.0;  // 0 = the scenario's default
  SimulatedSensors sensors;
  std::vector<uint64_t> seeds;
  // bag, euroc: absolute paths; ground_truth empty when the input has none
  std::string path, ground_truth;
  std::string gt_format = "tum";  // tum | euroc (an ASL state_groundtruth csv)
};

// One axis of the parameter grid: the deployment value at `pointer` takes each of `values`.
struct OverrideAxis {
  std::string pointer;
  std::vector<nlohmann::json> values;
  bool create = false;  // the key may be absent (its parent object must exist); no type check
};

struct EvalSettings {
  std::string align = "se3";
  double rpe_delta = 1.0;
  std::string rpe_unit = "m";
  double max_time_diff = 0.01;
};

// The metric groups; each adds its own columns to the results (docs/sweep.md).
const std::vector<std::string>& metricGroupNames();  // ate rpe real_time_factor timing factors

struct SweepSpec {
  std::string file;  // absolute path of the sweep file
  std::string name;
  std::vector<DeploymentEntry> deployments;
  std::vector<InputEntry> inputs;
  std::vector<OverrideAxis> overrides;
  std::vector<std::string> metrics;  // subset of metricGroupNames(), in that order
  EvalSettings eval;
  std::string bag_cache;  // absolute; empty = <out>/bags
  bool keep_bags = true;  // false: a simulated bag is deleted once every job using it has a result
};

// Reads and validates a sweep file. Relative paths are relative to the sweep file's directory;
// `${VAR}` / `${VAR:-default}` are substituted as in the deployment file. Throws SweepError.
SweepSpec loadSweepSpec(const std::string& path);

// Applies one override to a resolved deployment document. Throws SweepError (message without
// the file prefix) when the pointer does not exist (unless axis.create), or when the value's
// JSON type differs from the one it replaces (an integer may not become a fraction).
void applyOverride(nlohmann::json& deployment, const OverrideAxis& axis,
                   const nlohmann::json& value);

// One cell of the grid: a deployment (with one value per override axis) on one input (and seed).
struct Job {
  size_t index = 0;
  std::string id;  // directory name under <out>/jobs, unique, stable across reruns
  std::string deployment, input, input_type;
  std::optional<uint64_t> seed;
  std::vector<nlohmann::json> override_values;  // one per SweepSpec::overrides axis
  std::string deployment_json;                  // the deployment the job runs (text)
  std::string input_path;                       // bag / EuRoC folder; for simulate: the cached bag
  std::string ground_truth, gt_format;
  std::string bag_key;      // simulate: the cache entry the bag and ground truth live in
  nlohmann::json simulate;  // simulate: {"scenario","seed","duration_s","motion","sensors"}
  std::string hash;         // of everything that defines the job's outputs (resume rule)
};

// The simulator's output identity in the bag cache: project version and simulator revision.
std::string simulatorVersion();

// Expands the grid: deployments (outer) x override combinations x inputs x seeds, reordered so
// that jobs sharing a simulated bag are adjacent (seed, input, deployment, overrides), which
// keeps few bags on disk at a time. Bag paths are placed in `bag_cache`. Throws SweepError for
// an empty grid or a deployment whose source type does not fit an input.
std::vector<Job> expandGrid(const SweepSpec& spec, const std::string& bag_cache);

// 64-bit FNV-1a of `text`, as 16 hex digits (a change detector, not a cryptographic hash).
std::string fnv1aHex(const std::string& text);

}  // namespace superodom::sweep
