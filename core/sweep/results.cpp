#include "core/sweep/results.h"

#include "core/io/atomic_file.h"
#include "core/sweep/sweep_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

namespace superodom::sweep {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string csvCell(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string o = "\"";
  for (char c : s) {
    if (c == '"') o += '"';
    o += c;
  }
  return o + "\"";
}

// Numbers as JSON writes them (the shortest text that reads back to the same double), so that
// two sweeps' CSV files compare equal exactly when their values do.
std::string cell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) return v.get<std::string>();
  return v.dump();
}

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string overridesLabel(const SweepResults& r, const ResultRow& row) {
  std::string s;
  for (size_t a = 0; a < row.overrides.size(); ++a) {
    if (a) s += ", ";
    s += r.override_pointers[a] + "=" + row.overrides[a].dump();
  }
  return s;
}

std::string fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof(b), "%.*f", decimals, v);
  return b;
}

}  // namespace

SweepResults collectResults(const Plan& plan) {
  SweepResults r;
  r.name = plan.doc.at("name");
  for (const auto& p : plan.doc.at("overrides")) r.override_pointers.push_back(p);
  std::set<std::string> columns;
  for (size_t i = 0; i < plan.size(); ++i) {
    const json& job = plan.job(i);
    ResultRow row;
    row.index = i;
    row.id = job.at("id");
    row.deployment = job.at("deployment");
    row.input = job.at("input");
    row.input_type = job.at("input_type");
    row.seed = job.at("seed");
    for (const auto& v : job.at("overrides")) row.overrides.push_back(v);
    row.metrics = json::object();
    const json res = readJobResult(plan, i);
    if (res.is_null()) {
      row.status = "missing";
      row.exit_status = -1;
      row.error = "no result (the job has not run, or was interrupted)";
      ++r.missing;
    } else if (res.value("status", "") == "ok" && jobComplete(plan, i)) {
      row.status = "ok";
      row.metrics = res.value("metrics", json::object());
      ++r.ok;
    } else if (res.value("status", "") == "ok") {
      row.status = "missing";
      row.exit_status = -1;
      row.error = "result.json lists an output that no longer exists";
      ++r.missing;
    } else {
      row.status = "failed";
      row.exit_status = res.value("exit_status", 1);
      row.step = res.value("step", "");
      row.error = res.value("error", "");
      ++r.failed;
    }
    if (!res.is_null()) {
      row.host = res.value("host", "");
      row.wall_time_s = res.value("wall_time_s", json());
      row.simulate_s = res.value("simulate_s", json());
    }
    for (auto it = row.metrics.begin(); it != row.metrics.end(); ++it) columns.insert(it.key());
    r.rows.push_back(std::move(row));
  }
  r.metric_columns.assign(columns.begin(), columns.end());
  return r;
}

std::vector<SummaryRow> summarize(const SweepResults& r) {
  std::vector<SummaryRow> out;
  std::map<std::tuple<std::string, std::string, std::string>, size_t> where;
  std::vector<std::vector<double>> ate, rpe, rtf;
  for (const auto& row : r.rows) {
    const auto key = std::make_tuple(row.deployment, overridesLabel(r, row), row.input);
    auto it = where.find(key);
    if (it == where.end()) {
      it = where.emplace(key, out.size()).first;
      SummaryRow s;
      s.deployment = row.deployment;
      s.overrides = std::get<1>(key);
      s.input = row.input;
      out.push_back(s);
      ate.emplace_back();
      rpe.emplace_back();
      rtf.emplace_back();
    }
    const size_t k = it->second;
    ++out[k].jobs;
    if (row.status != "ok") continue;
    ++out[k].ok;
    const auto add = [&](std::vector<double>& v, const char* name) {
      if (row.metrics.contains(name)) v.push_back(row.metrics[name].get<double>());
    };
    add(ate[k], "ate_trans_rmse_m");
    add(rpe[k], "rpe_trans_rmse_m");
    add(rtf[k], "real_time_factor");
  }
  for (size_t k = 0; k < out.size(); ++k) {
    out[k].ate_median_m = median(ate[k]);
    out[k].ate_worst_m = ate[k].empty() ? NAN : *std::max_element(ate[k].begin(), ate[k].end());
    out[k].rpe_median_m = median(rpe[k]);
    out[k].rtf_median = median(rtf[k]);
  }
  return out;
}

std::string resultsCsv(const SweepResults& r) {
  std::ostringstream o;
  std::vector<std::string> head = {"index", "id", "deployment", "input", "input_type", "seed"};
  for (const auto& p : r.override_pointers) head.push_back(p);
  for (const char* c :
       {"status", "exit_status", "step", "error", "wall_time_s", "simulate_s", "host"})
    head.push_back(c);
  for (const auto& c : r.metric_columns) head.push_back(c);
  for (size_t i = 0; i < head.size(); ++i) o << (i ? "," : "") << csvCell(head[i]);
  o << "\n";
  for (const auto& row : r.rows) {
    std::vector<std::string> cells = {std::to_string(row.index),
                                      row.id,
                                      row.deployment,
                                      row.input,
                                      row.input_type,
                                      cell(row.seed)};
    for (const auto& v : row.overrides) cells.push_back(cell(v));
    cells.insert(cells.end(), {row.status, std::to_string(row.exit_status), row.step, row.error,
                               cell(row.wall_time_s), cell(row.simulate_s), row.host});
    for (const auto& c : r.metric_columns) {
      cells.push_back(row.metrics.contains(c) ? cell(row.metrics[c]) : "");
    }
    for (size_t i = 0; i < cells.size(); ++i) o << (i ? "," : "") << csvCell(cells[i]);
    o << "\n";
  }
  return o.str();
}

json resultsJson(const SweepResults& r) {
  json jobs = json::array();
  for (const auto& row : r.rows) {
    json ov = json::object();
    for (size_t a = 0; a < row.overrides.size(); ++a) ov[r.override_pointers[a]] = row.overrides[a];
    jobs.push_back({{"index", row.index},
                    {"id", row.id},
                    {"deployment", row.deployment},
                    {"input", row.input},
                    {"input_type", row.input_type},
                    {"seed", row.seed},
                    {"overrides", ov},
                    {"status", row.status},
                    {"exit_status", row.exit_status},
                    {"step", row.step},
                    {"error", row.error},
                    {"wall_time_s", row.wall_time_s},
                    {"simulate_s", row.simulate_s},
                    {"host", row.host},
                    {"metrics", row.metrics}});
  }
  return {{"sweep", r.name},         {"jobs_total", r.rows.size()}, {"jobs_ok", r.ok},
          {"jobs_failed", r.failed}, {"jobs_missing", r.missing},   {"jobs", jobs}};
}

std::string summaryMarkdown(const SweepResults& r) {
  std::ostringstream o;
  o << "# Sweep " << r.name << "\n\n"
    << r.rows.size() << " jobs: " << r.ok << " ok, " << r.failed << " failed, " << r.missing
    << " missing. ATE and RPE are the translation RMSE of `superodom eval` (median and worst "
       "over the seeds of each row); RTF is input time over wall time.\n\n";
  const bool has_ov = !r.override_pointers.empty();
  o << "| deployment |" << (has_ov ? " overrides |" : "")
    << " input | ok/jobs | ATE median [mm] | ATE worst [mm] | RPE median [mm] | RTF median |\n"
    << "|---|" << (has_ov ? "---|" : "") << "---|---:|---:|---:|---:|---:|\n";
  for (const auto& s : summarize(r)) {
    o << "| " << s.deployment << " |" << (has_ov ? " " + s.overrides + " |" : "") << " " << s.input
      << " | " << s.ok << "/" << s.jobs << " | " << fixed(s.ate_median_m * 1e3, 2) << " | "
      << fixed(s.ate_worst_m * 1e3, 2) << " | " << fixed(s.rpe_median_m * 1e3, 2) << " | "
      << fixed(s.rtf_median, 2) << " |\n";
  }
  std::vector<const ResultRow*> bad;
  for (const auto& row : r.rows) {
    if (row.status != "ok") bad.push_back(&row);
  }
  if (!bad.empty()) {
    o << "\nJobs without results:\n\n";
    for (const auto* row : bad) {
      o << "- `" << row->id << "`: " << row->status << (row->step.empty() ? "" : " in " + row->step)
        << " (exit status " << row->exit_status << "): " << row->error << "\n";
    }
  }
  return o.str();
}

void writeResults(const Plan& plan, const SweepResults& results, std::ostream& out) {
  const fs::path dir(plan.dir);
  writeFileAtomically((dir / "results.csv").string(), resultsCsv(results));
  writeFileAtomically((dir / "results.json").string(), resultsJson(results).dump(2) + "\n");
  const std::string md = summaryMarkdown(results);
  writeFileAtomically((dir / "summary.md").string(), md);
  const auto plots = writeSweepPlots(results, (dir / "plots").string());
  out << md;
  out << "\nresults: " << (dir / "results.csv").string() << ", " << (dir / "results.json").string()
      << ", " << (dir / "summary.md").string();
  if (!plots.empty()) out << ", " << plots.size() << " plot(s) in " << (dir / "plots").string();
  out << "\n";
}

}  // namespace superodom::sweep
