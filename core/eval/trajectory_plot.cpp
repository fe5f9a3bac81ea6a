#include "core/eval/trajectory_plot.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/eval/plot_canvas.h"
#include "core/io/atomic_file.h"

namespace superodom {
namespace {

using plot::Axes;
using plot::Canvas;
using plot::kBlack;
using plot::Rgb;
const Rgb kGt{40, 40, 40};
const Rgb kEst{0, 114, 189};
const Rgb kErr{217, 83, 25};

void drawLegend(Canvas& c, double x, double y, const std::vector<std::pair<std::string, Rgb>>& e) {
  for (size_t i = 0; i < e.size(); ++i) {
    const double yy = y + 18.0 * static_cast<double>(i);
    c.polyline({{x, yy - 4}, {x + 24, yy - 4}}, e[i].second, 2.5);
    c.text(e[i].first, {x + 30, yy}, 12, kBlack, 0);
  }
}

void render(Canvas& c, const TrajectoryPlotData& d) {
  // Left: top view with equal aspect so that shapes are not distorted.
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (const auto* traj : {&d.gt, &d.est_aligned}) {
    for (const auto& sp : *traj) {
      xmin = std::min(xmin, sp.p.x());
      xmax = std::max(xmax, sp.p.x());
      ymin = std::min(ymin, sp.p.y());
      ymax = std::max(ymax, sp.p.y());
    }
  }
  const double span = std::max({xmax - xmin, ymax - ymin, 1e-3}) * 1.08;
  const double cx = 0.5 * (xmin + xmax), cy = 0.5 * (ymin + ymax);
  Axes top{80, 70, 480, 470, cx - span / 2, cx + span / 2, cy - span / 2, cy + span / 2};
  drawAxes(c, top, "x [m]", "y [m]", "top view (aligned)");
  for (const auto& [traj, col] :
       {std::make_pair(&d.gt, kGt), std::make_pair(&d.est_aligned, kEst)}) {
    std::vector<cv::Point2d> pts;
    pts.reserve(traj->size());
    for (const auto& sp : *traj) pts.push_back(top.map(sp.p.x(), sp.p.y()));
    c.polyline(pts, col, 1.5);
  }
  drawLegend(c, top.px0 + 10, top.py0 + 18, {{"ground truth", kGt}, {"estimate", kEst}});

  // Right: translation error over time since the first associated pose.
  const double t0 = static_cast<double>(d.gt.front().t);
  const double t_end = (static_cast<double>(d.gt.back().t) - t0) * 1e-9;
  const double emax = *std::max_element(d.ate_translation.begin(), d.ate_translation.end());
  Axes err{700, 70, 460, 470, 0.0, std::max(t_end, 1e-3), 0.0, std::max(emax * 1.1, 1e-6)};
  drawAxes(c, err, "time [s]", "error [m]", "absolute translation error");
  std::vector<cv::Point2d> pts;
  for (size_t i = 0; i < d.gt.size(); ++i) {
    pts.push_back(err.map((static_cast<double>(d.gt[i].t) - t0) * 1e-9, d.ate_translation[i]));
  }
  c.polyline(pts, kErr, 1.5);
  drawLegend(c, err.px0 + 10, err.py0 + 18, {{"|p_gt - p_est|", kErr}});
  c.text(d.title, {600, 22}, 16, kBlack, 1);
}

}  // namespace

std::vector<double> niceTicks(double lo, double hi, int target_count) {
  return plot::niceTicks(lo, hi, target_count);
}

void writeTrajectoryPlot(const std::string& path, const TrajectoryPlotData& data) {
  if (data.gt.empty() || data.gt.size() != data.est_aligned.size() ||
      data.gt.size() != data.ate_translation.size()) {
    throw std::invalid_argument("writeTrajectoryPlot: empty or inconsistent data for '" + path +
                                "'");
  }
  plot::writeCanvas(path, 1200, 620, [&](Canvas& c) { render(c, data); });
}

}  // namespace superodom
