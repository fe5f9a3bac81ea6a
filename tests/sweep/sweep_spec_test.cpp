// The sweep file and its grid: every bad input is one error naming the file and the JSON path
// before anything runs; the grid's order, ids, overrides and definition hashes.
#include <gtest/gtest.h>

#include "core/sweep/sweep_spec.h"

#include <filesystem>
#include <fstream>

namespace {

namespace fs = std::filesystem;
using namespace superodom::sweep;
using nlohmann::json;

const std::string kConfigs = std::string(SUPERODOM_SOURCE_DIR) + "/configs";

std::string writeSweep(const std::string& name, const json& doc) {
  const fs::path dir = fs::path(::testing::TempDir()) / "sweep_spec";
  fs::create_directories(dir);
  const std::string path = (dir / (name + ".json")).string();
  std::ofstream(path) << doc.dump(2);
  return path;
}

json basic() {
  return {{"name", "t"},
          {"deployments", {kConfigs + "/sim_lio.json", kConfigs + "/sim_lidar_only.json"}},
          {"inputs",
           {{{"type", "simulate"}, {"scenario", "courtyard"}},
            {{"type", "simulate"}, {"scenario", "corridor"}, {"seeds", {7}}}}},
          {"seeds", {1, 2}},
          {"duration_s", 3},
          {"sensors", {{"camera", false}, {"gnss", false}, {"wheel", false}}}};
}

// The error message of loading `doc`, which must fail.
std::string errorOf(const std::string& name, const json& doc) {
  const std::string path = writeSweep(name, doc);
  try {
    const SweepSpec s = loadSweepSpec(path);
    (void)expandGrid(s, "/tmp/bags");
  } catch (const SweepError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(fs::absolute(path).lexically_normal().string() + ": ", 0), 0u) << m;
    return m;
  }
  ADD_FAILURE() << name << ": no error";
  return "";
}

TEST(SweepSpec, GridOrderIdsAndSharedBags) {
  const SweepSpec s = loadSweepSpec(writeSweep("basic", basic()));
  ASSERT_EQ(s.deployments.size(), 2u);
  EXPECT_EQ(s.deployments[0].name, "sim_lio");
  EXPECT_EQ(s.inputs[0].seeds, (std::vector<uint64_t>{1, 2}));
  EXPECT_EQ(s.inputs[1].seeds, (std::vector<uint64_t>{7}));
  EXPECT_FALSE(s.inputs[0].sensors.camera);
  const auto jobs = expandGrid(s, "/tmp/bags");
  // seed-major, then input, then deployment: (1, courtyard), (7, corridor), (2, courtyard)
  ASSERT_EQ(jobs.size(), 6u);
  const std::vector<std::string> ids = {"sim_lio.courtyard.s1", "sim_lidar_only.courtyard.s1",
                                        "sim_lio.corridor.s7",  "sim_lidar_only.corridor.s7",
                                        "sim_lio.courtyard.s2", "sim_lidar_only.courtyard.s2"};
  for (size_t i = 0; i < jobs.size(); ++i) {
    EXPECT_EQ(jobs[i].id, ids[i]);
    EXPECT_EQ(jobs[i].index, i);
  }
  // The two deployments share one bag per scenario and seed; the bag key names the simulator.
  EXPECT_EQ(jobs[0].bag_key, jobs[1].bag_key);
  EXPECT_NE(jobs[0].bag_key, jobs[4].bag_key);
  EXPECT_EQ(jobs[0].input_path, jobs[1].input_path);
  EXPECT_EQ(jobs[0].simulate.at("simulator"), simulatorVersion());
  EXPECT_EQ(jobs[0].simulate.at("duration_s"), 3.0);
  EXPECT_NE(jobs[0].hash, jobs[1].hash);
  // Same file, same hashes.
  const auto again = expandGrid(loadSweepSpec(writeSweep("basic2", basic())), "/tmp/bags");
  for (size_t i = 0; i < jobs.size(); ++i) EXPECT_EQ(jobs[i].hash, again[i].hash);
}

TEST(SweepSpec, OverridesExpandTheGridAndReachTheDeployment) {
  json d = basic();
  d["overrides"] = {{"/estimator/window_size", {8, 12}},
                    {"/plugins/0/weighting/gate_sigmas", {6.0, 8}}};
  const auto jobs = expandGrid(loadSweepSpec(writeSweep("ov", d)), "/tmp/bags");
  ASSERT_EQ(jobs.size(), 6u * 4u);
  // The last axis varies fastest.
  EXPECT_EQ(jobs[0].override_values, (std::vector<json>{8, 6.0}));
  EXPECT_EQ(jobs[1].override_values, (std::vector<json>{8, 8}));
  EXPECT_EQ(jobs[2].override_values, (std::vector<json>{12, 6.0}));
  const json dep = json::parse(jobs[2].deployment_json);
  EXPECT_EQ(dep["estimator"]["window_size"], 12);
  EXPECT_EQ(dep["plugins"][0]["weighting"]["gate_sigmas"], 6.0);
  EXPECT_NE(jobs[0].id, jobs[1].id);
  EXPECT_NE(jobs[0].hash, jobs[1].hash);
  EXPECT_NE(jobs[0].id.find(".o8_6.0-"), std::string::npos) << jobs[0].id;

  // "create" adds a plugin parameter the deployment leaves at the plugin's default.
  json c = basic();
  c["overrides"] = {{"/plugins/0/params/voxel_size", {{"values", {0.2, 0.4}}, {"create", true}}}};
  const auto cj = expandGrid(loadSweepSpec(writeSweep("create", c)), "/tmp/bags");
  ASSERT_EQ(cj.size(), 12u);
  EXPECT_EQ(json::parse(cj[1].deployment_json)["plugins"][0]["params"]["voxel_size"], 0.4);
}

TEST(SweepSpec, ApplyOverrideChecksPointerAndType) {
  json dep = {{"a", {{"i", 3}, {"f", 0.5}, {"s", "x"}, {"b", true}}}};
  OverrideAxis ax;
  ax.pointer = "/a/f";
  applyOverride(dep, ax, 2);  // an integer may replace a fraction
  EXPECT_EQ(dep["a"]["f"], 2);
  ax.pointer = "/a/i";
  EXPECT_THROW(applyOverride(dep, ax, 2.5), SweepError);
  EXPECT_THROW(applyOverride(dep, ax, "3"), SweepError);
  ax.pointer = "/a/b";
  EXPECT_THROW(applyOverride(dep, ax, 1), SweepError);
  ax.pointer = "/a/missing";
  EXPECT_THROW(applyOverride(dep, ax, 1), SweepError);
  ax.create = true;
  applyOverride(dep, ax, 1);
  EXPECT_EQ(dep["a"]["missing"], 1);
  ax.pointer = "/nope/x";  // create needs an existing parent object
  EXPECT_THROW(applyOverride(dep, ax, 1), SweepError);
}

TEST(SweepSpec, BadInputIsOneErrorWithItsPath) {
  json d = basic();
  d["deployments"][1] = kConfigs + "/no_such.json";
  EXPECT_NE(errorOf("unknown_dep", d).find("/deployments/1: deployment file '"), std::string::npos);

  d = basic();
  d["inputs"].push_back({{"type", "bag"}, {"path", "/nonexistent/x.bag"}});
  EXPECT_NE(
      errorOf("missing_bag", d).find("/inputs/2/path: bag '/nonexistent/x.bag' does not exist"),
      std::string::npos);

  d = basic();
  d["overrides"] = {{"/plugins/0/params/voxel_size", {0.2}}};
  const std::string nop = errorOf("no_pointer", d);
  EXPECT_NE(nop.find("/overrides/~1plugins~10~1params~1voxel_size"), std::string::npos) << nop;
  EXPECT_NE(nop.find("does not exist in the deployment"), std::string::npos) << nop;

  d = basic();
  d["overrides"] = {{"/estimator/window_size", {"ten"}}};
  const std::string wt = errorOf("wrong_type", d);
  EXPECT_NE(wt.find("is a string but the deployment holds an integer"), std::string::npos) << wt;
  EXPECT_NE(wt.find("deployment 'sim_lio'"), std::string::npos) << wt;

  d = basic();
  d["overrides"] = {{"/estimator/window_size", {-3}}};  // right type, invalid deployment
  EXPECT_NE(errorOf("invalid_value", d).find("/estimator/window_size"), std::string::npos);

  d = basic();
  d["overrides"] = {{"/estimator/window_size", json::array()}};
  EXPECT_NE(errorOf("empty_axis", d).find("empty list of values (empty grid)"), std::string::npos);

  d = basic();
  d["seeds"] = json::array();
  d["inputs"] = {{{"type", "simulate"}, {"scenario", "courtyard"}}};
  EXPECT_NE(errorOf("no_seeds", d).find("/inputs/0/seeds: no seeds"), std::string::npos);

  d = basic();
  d["deployments"] = json::array();
  EXPECT_NE(errorOf("no_deployments", d).find("/deployments: expected a non-empty array"),
            std::string::npos);

  d = basic();
  d["inputs"][0]["scenario"] = "courtyrd";
  EXPECT_NE(errorOf("scenario", d).find("did you mean 'courtyard'?"), std::string::npos);

  d = basic();
  d["inputs"][1]["name"] = "courtyard";
  EXPECT_NE(errorOf("dup_input", d).find("/inputs/1: input name 'courtyard' is used twice"),
            std::string::npos);

  d = basic();
  d["metrics"] = {"ate", "speed"};
  EXPECT_NE(errorOf("metric", d).find("/metrics/1: unknown metric group 'speed'"),
            std::string::npos);

  d = basic();
  d["inputs"][0]["seed"] = 3;  // misspelt key
  EXPECT_NE(errorOf("unknown_key", d).find("/inputs/0/seed: unknown key (did you mean 'seeds'?)"),
            std::string::npos);

  // A bag input needs ground truth for the trajectory metrics.
  const std::string bag = (fs::path(::testing::TempDir()) / "sweep_spec" / "empty.bag").string();
  std::ofstream(bag) << "x";
  d = basic();
  d["inputs"].push_back({{"type", "bag"}, {"path", bag}});
  EXPECT_NE(errorOf("bag_no_gt", d).find("/inputs/2/ground_truth: required for the ate/rpe"),
            std::string::npos);

  // A EuRoC folder cannot feed a rosbag deployment.
  const std::string euroc = (fs::path(::testing::TempDir()) / "sweep_spec" / "mav0").string();
  fs::create_directories(euroc);
  d = basic();
  d["inputs"] = {{{"type", "euroc"}, {"path", euroc}, {"name", "e"}}};
  d["metrics"] = {"real_time_factor"};
  EXPECT_NE(errorOf("euroc_vs_bag", d)
                .find("input 'e' is a EuRoC folder but deployment 'sim_lio' reads a rosbag"),
            std::string::npos);

  const std::string syntax = writeSweep("syntax", json());
  std::ofstream(syntax) << "{\"name\": \"x\",}";
  EXPECT_THROW(loadSweepSpec(syntax), SweepError);
  EXPECT_THROW(loadSweepSpec("/nonexistent/sweep.json"), SweepError);
}

TEST(SweepSpec, HashIsFnv1a) {
  // Published FNV-1a 64-bit test vectors.
  EXPECT_EQ(fnv1aHex(""), "cbf29ce484222325");
  EXPECT_EQ(fnv1aHex("a"), "af63dc4c8601ec8c");
}

}  // namespace
