#include "core/sweep/sweep_plot.h"

#include "core/eval/plot_canvas.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

namespace superodom::sweep {

namespace fs = std::filesystem;
using plot::Axes;
using plot::Canvas;
using plot::Rgb;

namespace {

const Rgb kBox{0, 114, 189};
const Rgb kDot{217, 83, 25};

// Linear interpolation between order statistics (the "type 7" quantile).
double quantile(const std::vector<double>& sorted, double q) {
  const double h = (static_cast<double>(sorted.size()) - 1.0) * q;
  const size_t lo = static_cast<size_t>(std::floor(h));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (h - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

struct Series {
  std::string label;
  std::vector<double> values_mm;
};

void render(Canvas& c, const std::string& title, const std::vector<Series>& series, int w, int h) {
  double vmax = 0.0;
  for (const auto& s : series) {
    for (double v : s.values_mm) vmax = std::max(vmax, v);
  }
  const double n = static_cast<double>(series.size());
  Axes a{90, 70, w - 130.0, h - 140.0, 0.0, n, 0.0, std::max(vmax * 1.1, 1e-3)};
  plot::drawAxes(c, a, "", "ATE [mm]", "", false);
  c.text(title, {w / 2.0, 24}, 15, plot::kBlack, 1);
  for (size_t k = 0; k < series.size(); ++k) {
    std::vector<double> v = series[k].values_mm;
    std::sort(v.begin(), v.end());
    const double xc = static_cast<double>(k) + 0.5, half = 0.28;
    const auto px = [&](double x, double y) { return a.map(x, y); };
    c.text(series[k].label, {px(xc, 0).x, a.py0 + a.ph + 20}, 12, plot::kBlack, 1);
    c.text("n=" + std::to_string(v.size()), {px(xc, 0).x, a.py0 + a.ph + 36}, 11, plot::kBlack, 1);
    if (v.empty()) continue;
    const double q1 = quantile(v, 0.25), med = quantile(v, 0.5), q3 = quantile(v, 0.75);
    // whiskers to min and max
    c.polyline({px(xc, v.front()), px(xc, q1)}, kBox, 1.5);
    c.polyline({px(xc, q3), px(xc, v.back())}, kBox, 1.5);
    c.polyline({px(xc - half / 2, v.front()), px(xc + half / 2, v.front())}, kBox, 1.5);
    c.polyline({px(xc - half / 2, v.back()), px(xc + half / 2, v.back())}, kBox, 1.5);
    c.polyline({px(xc - half, q1), px(xc + half, q1), px(xc + half, q3), px(xc - half, q3),
                px(xc - half, q1)},
               kBox, 1.5);
    c.polyline({px(xc - half, med), px(xc + half, med)}, kBox, 3.0);
    for (size_t i = 0; i < v.size(); ++i) {
      // Jobs as short marks spread across the box so that equal values stay visible.
      const double dx = v.size() > 1 ? -half * 0.6 + 1.2 * half * static_cast<double>(i) /
                                                         static_cast<double>(v.size() - 1)
                                     : 0.0;
      const cv::Point2d p = px(xc + dx, v[i]);
      c.polyline({{p.x - 3, p.y}, {p.x + 3, p.y}}, kDot, 2.0);
      c.polyline({{p.x, p.y - 3}, {p.x, p.y + 3}}, kDot, 2.0);
    }
  }
}

}  // namespace

std::vector<std::string> writeSweepPlots(const SweepResults& results, const std::string& dir) {
  // input -> (deployment label -> values), in first-seen order
  std::vector<std::string> inputs;
  std::map<std::string, std::vector<Series>> by_input;
  bool any = false;
  for (const auto& row : results.rows) {
    if (!by_input.count(row.input)) inputs.push_back(row.input);
    auto& list = by_input[row.input];
    std::string label = row.deployment;
    for (const auto& v : row.overrides) label += " " + v.dump();
    auto it =
        std::find_if(list.begin(), list.end(), [&](const Series& s) { return s.label == label; });
    if (it == list.end()) {
      list.push_back({label, {}});
      it = list.end() - 1;
    }
    if (row.status == "ok" && row.metrics.contains("ate_trans_rmse_m")) {
      it->values_mm.push_back(row.metrics["ate_trans_rmse_m"].get<double>() * 1e3);
      any = true;
    }
  }
  std::vector<std::string> written;
  if (!any) return written;
  fs::create_directories(dir);
  for (const auto& in : inputs) {
    const auto& series = by_input[in];
    const bool has = std::any_of(series.begin(), series.end(),
                                 [](const Series& s) { return !s.values_mm.empty(); });
    if (!has) continue;
    const int w = std::max(480, 120 + 150 * static_cast<int>(series.size())), h = 480;
    const std::string title = results.name + ": " + in + " (ATE translation RMSE per job)";
    for (const char* ext : {".png", ".svg"}) {
      const std::string path = (fs::path(dir) / ("ate_" + in + ext)).string();
      plot::writeCanvas(path, w, h, [&](Canvas& c) { render(c, title, series, w, h); });
      written.push_back(path);
    }
  }
  return written;
}

}  // namespace superodom::sweep
