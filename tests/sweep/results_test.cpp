// Results from the jobs' result.json files, without running anything: the resume rule (hash,
// status, outputs), rows for failed and missing jobs, the summary's median and worst, CSV
// quoting, Slurm array ranges.
#include <gtest/gtest.h>

#include "core/sweep/plan.h"
#include "core/sweep/results.h"
#include "core/sweep/slurm_backend.h"

#include <cmath>
#include <filesystem>
#include <fstream>

namespace {

namespace fs = std::filesystem;
using namespace superodom::sweep;
using nlohmann::json;

const std::string kConfigs = std::string(SUPERODOM_SOURCE_DIR) + "/configs";

struct Fixture {
  Plan plan;
  std::string dir;
};

Fixture makePlan(const std::string& name) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("sweep_results_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const json doc = {{"name", "r"},
                    {"deployments", {kConfigs + "/sim_lio.json"}},
                    {"inputs", {{{"type", "simulate"}, {"scenario", "courtyard"}}}},
                    {"seeds", {1, 2, 3, 4}}};
  std::ofstream((dir / "sweep.json").string()) << doc.dump();
  const SweepSpec spec = loadSweepSpec((dir / "sweep.json").string());
  const auto jobs = expandGrid(spec, (dir / "bags").string());
  return {writePlan((dir / "out").string(), spec, jobs, (dir / "bags").string(), "/bin/true"),
          dir.string()};
}

void writeResult(const Plan& p, size_t i, const std::string& status, double ate,
                 const std::string& hash = "") {
  fs::create_directories(p.jobDir(i) + "/out");
  std::ofstream(p.jobDir(i) + "/out/trajectory.tum") << "x\n";
  json r = {{"hash", hash.empty() ? p.job(i).at("hash").get<std::string>() : hash},
            {"status", status},
            {"exit_status", status == "ok" ? 0 : 134},
            {"step", status == "ok" ? "" : "run"},
            {"error", status == "ok" ? "" : "superodom run: error: boom, \"quoted\""},
            {"wall_time_s", 1.5},
            {"metrics", {{"ate_trans_rmse_m", ate}}},
            {"outputs", {"out/trajectory.tum"}}};
  std::ofstream(p.resultPath(i)) << r.dump();
}

TEST(SweepResults, ResumeRuleAndRows) {
  const Fixture f = makePlan("rows");
  const Plan& p = f.plan;
  ASSERT_EQ(p.size(), 4u);
  writeResult(p, 0, "ok", 0.003);
  writeResult(p, 1, "ok", 0.001);
  writeResult(p, 2, "failed", 0.0);
  writeResult(p, 3, "ok", 0.002, "0000000000000000");  // another definition: not this job's
  EXPECT_TRUE(jobComplete(p, 0));
  EXPECT_TRUE(jobComplete(p, 1));
  EXPECT_FALSE(jobComplete(p, 2));  // failed jobs are redone
  EXPECT_FALSE(jobComplete(p, 3));
  fs::remove(p.jobDir(1) + "/out/trajectory.tum");  // an output gone: redo
  EXPECT_FALSE(jobComplete(p, 1));
  std::ofstream(p.jobDir(1) + "/out/trajectory.tum") << "x\n";

  // The plan reads back as written.
  const Plan again = loadPlan(p.dir);
  EXPECT_EQ(again.size(), 4u);
  EXPECT_EQ(again.job(2).at("id"), "sim_lio.courtyard.s3");

  const SweepResults r = collectResults(p);
  EXPECT_EQ(r.ok, 2u);
  EXPECT_EQ(r.failed, 1u);
  EXPECT_EQ(r.missing, 1u);
  EXPECT_EQ(r.rows[2].status, "failed");
  EXPECT_EQ(r.rows[2].exit_status, 134);
  EXPECT_EQ(r.rows[3].status, "missing");
  const auto s = summarize(r);
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].jobs, 4u);
  EXPECT_EQ(s[0].ok, 2u);
  EXPECT_DOUBLE_EQ(s[0].ate_median_m, 0.002);
  EXPECT_DOUBLE_EQ(s[0].ate_worst_m, 0.003);
  EXPECT_TRUE(std::isnan(s[0].rpe_median_m));

  const std::string csv = resultsCsv(r);
  EXPECT_NE(csv.find("index,id,deployment,input,input_type,seed,status,exit_status,step,error,"
                     "wall_time_s,simulate_s,host,ate_trans_rmse_m\n"),
            std::string::npos)
      << csv;
  EXPECT_NE(csv.find("0,sim_lio.courtyard.s1,sim_lio,courtyard,simulate,1,ok,0,,,1.5,,,0.003\n"),
            std::string::npos)
      << csv;
  // An error with a comma and quotes is one quoted cell.
  EXPECT_NE(csv.find(",failed,134,run,\"superodom run: error: boom, \"\"quoted\"\"\",1.5,"),
            std::string::npos)
      << csv;
  const json j = resultsJson(r);
  EXPECT_EQ(j["jobs"].size(), 4u);
  EXPECT_EQ(j["jobs_failed"], 1);
  const std::string md = summaryMarkdown(r);
  EXPECT_NE(md.find("| sim_lio | courtyard | 2/4 | 2.00 | 3.00 | - |"), std::string::npos) << md;
  EXPECT_NE(md.find("`sim_lio.courtyard.s3`: failed in run (exit status 134)"), std::string::npos);

  std::ostringstream out;
  writeResults(p, r, out);
  for (const char* f2 : {"results.csv", "results.json", "summary.md", "plots/ate_courtyard.png",
                         "plots/ate_courtyard.svg"}) {
    EXPECT_TRUE(fs::is_regular_file(fs::path(p.dir) / f2)) << f2;
  }
  std::ifstream svg(fs::path(p.dir) / "plots/ate_courtyard.svg");
  std::stringstream ss;
  ss << svg.rdbuf();
  EXPECT_NE(ss.str().find("n=2"), std::string::npos);
}

TEST(SweepResults, LoadPlanNamesTheProblem) {
  const fs::path dir = fs::path(::testing::TempDir()) / "sweep_results_noplan";
  fs::create_directories(dir);
  try {
    loadPlan(dir.string());
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("holds no sweep (no plan.json"), std::string::npos);
  }
}

TEST(SweepSlurm, ArrayRanges) {
  EXPECT_EQ(arrayRanges({0, 1, 2, 3, 5, 7, 8, 9}), "0-3,5,7-9");
  EXPECT_EQ(arrayRanges({4}), "4");
  EXPECT_EQ(arrayRanges({}), "");
}

}  // namespace
