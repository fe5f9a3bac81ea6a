// Results of a sweep, built from what the jobs wrote (their result.json files), whichever
// backend ran them: OUT/results.csv and results.json (one row per job), OUT/summary.md
// (per deployment and input: median and worst over seeds, counts), OUT/plots/.
#pragma once

#include "core/sweep/plan.h"

#include <nlohmann/json.hpp>

#include <ostream>
#include <string>
#include <vector>

namespace superodom::sweep {

struct ResultRow {
  size_t index = 0;
  std::string id, deployment, input, input_type;
  nlohmann::json seed;                    // number or null
  std::vector<nlohmann::json> overrides;  // one per axis
  std::string status;                     // ok | failed | missing
  int exit_status = 0;
  std::string step, error, host;
  nlohmann::json wall_time_s, simulate_s;  // number or null
  nlohmann::json metrics;                  // object name -> number
};

struct SweepResults {
  std::string name;
  std::vector<std::string> override_pointers;
  std::vector<std::string> metric_columns;  // union over rows, sorted
  std::vector<ResultRow> rows;              // plan order
  size_t ok = 0, failed = 0, missing = 0;
};

SweepResults collectResults(const Plan& plan);

// One summary group: a deployment (with its override values) on one input, over seeds.
struct SummaryRow {
  std::string deployment, overrides, input;
  size_t jobs = 0, ok = 0;
  double ate_median_m = 0, ate_worst_m = 0;  // of ate_trans_rmse_m; NaN without values
  double rpe_median_m = 0;                   // of rpe_trans_rmse_m
  double rtf_median = 0;                     // of real_time_factor
};
std::vector<SummaryRow> summarize(const SweepResults& results);

std::string resultsCsv(const SweepResults& results);
nlohmann::json resultsJson(const SweepResults& results);
std::string summaryMarkdown(const SweepResults& results);

// Writes results.csv, results.json, summary.md and the plots into plan.dir (each atomically)
// and prints the summary on `out`.
void writeResults(const Plan& plan, const SweepResults& results, std::ostream& out);

}  // namespace superodom::sweep
