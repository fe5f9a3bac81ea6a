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

#include "core/io/atomic_file.h"

namespace superodom {
namespace {

struct Rgb {
  int r, g, b;
};
const Rgb kBlack{0, 0, 0};
const Rgb kGrid{220, 220, 220};
const Rgb kGt{40, 40, 40};
const Rgb kEst{0, 114, 189};
const Rgb kErr{217, 83, 25};

// The drawing primitives both back ends implement; coordinates in pixels, y down.
class Canvas {
 public:
  virtual ~Canvas() = default;
  virtual void polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width,
                        bool dashed = false) = 0;
  // anchor: 0 left, 1 centre, 2 right.
  virtual void text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) = 0;
};

class SvgCanvas : public Canvas {
 public:
  SvgCanvas(int w, int h) {
    out_ =
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" "
        "width=\"" +
        std::to_string(w) + "\" height=\"" + std::to_string(h) + "\" viewBox=\"0 0 " +
        std::to_string(w) + " " + std::to_string(h) + "\">\n" +
        "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  }
  void polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) override {
    if (pts.size() < 2) return;
    out_ += "<polyline fill=\"none\" stroke=\"" + color(c) + "\" stroke-width=\"" + num(width) +
            "\"" + (dashed ? " stroke-dasharray=\"4,3\"" : "") + " points=\"";
    for (const auto& p : pts) out_ += num(p.x) + "," + num(p.y) + " ";
    out_ += "\"/>\n";
  }
  void text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) override {
    static const char* kAnchor[] = {"start", "middle", "end"};
    out_ += "<text x=\"" + num(at.x) + "\" y=\"" + num(at.y) + "\" font-family=\"sans-serif\" " +
            "font-size=\"" + num(size) + "\" fill=\"" + color(c) + "\" text-anchor=\"" +
            kAnchor[anchor] + "\">" + escape(s) + "</text>\n";
  }
  std::string finish() { return out_ + "</svg>\n"; }

 private:
  static std::string num(double v) {
    char b[32];
    std::snprintf(b, sizeof(b), "%.2f", v);
    return b;
  }
  static std::string color(Rgb c) {
    char b[16];
    std::snprintf(b, sizeof(b), "#%02x%02x%02x", c.r, c.g, c.b);
    return b;
  }
  static std::string escape(const std::string& s) {
    std::string o;
    for (char ch : s) {
      if (ch == '<')
        o += "&lt;";
      else if (ch == '>')
        o += "&gt;";
      else if (ch == '&')
        o += "&amp;";
      else
        o += ch;
    }
    return o;
  }
  std::string out_;
};

class RasterCanvas : public Canvas {
 public:
  RasterCanvas(int w, int h) : img_(h, w, CV_8UC3, cv::Scalar(255, 255, 255)) {}
  void polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) override {
    const cv::Scalar col(c.b, c.g, c.r);
    const int w = std::max(1, static_cast<int>(std::lround(width)));
    for (size_t i = 1; i < pts.size(); ++i) {
      if (dashed && i % 2 == 0) continue;
      cv::line(img_, pts[i - 1], pts[i], col, w, cv::LINE_AA);
    }
  }
  void text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) override {
    const double scale = size / 30.0;  // Hershey simplex is ~30 px tall at scale 1
    int base = 0;
    const cv::Size sz = cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
    const double x = at.x - (anchor == 1 ? sz.width / 2.0 : anchor == 2 ? sz.width : 0.0);
    cv::putText(img_, s, cv::Point(static_cast<int>(x), static_cast<int>(at.y)),
                cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(c.b, c.g, c.r), 1, cv::LINE_AA);
  }
  const cv::Mat& image() const { return img_; }

 private:
  cv::Mat img_;
};

std::string tickLabel(double v, double step) {
  const int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  char b[32];
  std::snprintf(b, sizeof(b), "%.*f", decimals, std::abs(v) < 1e-12 * step ? 0.0 : v);
  return b;
}

// A rectangular plot area mapping data coordinates to pixels.
struct Axes {
  double px0, py0, pw, ph;  // pixel rectangle (top-left, size)
  double x0, x1, y0, y1;    // data range
  cv::Point2d map(double x, double y) const {
    return {px0 + (x - x0) / (x1 - x0) * pw, py0 + ph - (y - y0) / (y1 - y0) * ph};
  }
};

void drawAxes(Canvas& c, const Axes& a, const std::string& xlabel, const std::string& ylabel,
              const std::string& title) {
  const auto xt = niceTicks(a.x0, a.x1), yt = niceTicks(a.y0, a.y1);
  const double xs = xt.size() > 1 ? xt[1] - xt[0] : 1.0, ys = yt.size() > 1 ? yt[1] - yt[0] : 1.0;
  for (double x : xt) {
    if (x < a.x0 - 1e-9 * xs || x > a.x1 + 1e-9 * xs) continue;
    const cv::Point2d p = a.map(x, a.y0);
    c.polyline({{p.x, a.py0}, {p.x, a.py0 + a.ph}}, kGrid, 1);
    c.polyline({{p.x, p.y}, {p.x, p.y + 5}}, kBlack, 1);
    c.text(tickLabel(x, xs), {p.x, p.y + 19}, 12, kBlack, 1);
  }
  for (double y : yt) {
    if (y < a.y0 - 1e-9 * ys || y > a.y1 + 1e-9 * ys) continue;
    const cv::Point2d p = a.map(a.x0, y);
    c.polyline({{a.px0, p.y}, {a.px0 + a.pw, p.y}}, kGrid, 1);
    c.polyline({{p.x - 5, p.y}, {p.x, p.y}}, kBlack, 1);
    c.text(tickLabel(y, ys), {p.x - 8, p.y + 4}, 12, kBlack, 2);
  }
  const double l = a.px0, t = a.py0, r = a.px0 + a.pw, b = a.py0 + a.ph;
  c.polyline({{l, t}, {r, t}, {r, b}, {l, b}, {l, t}}, kBlack, 1);
  c.text(xlabel, {l + a.pw / 2, b + 40}, 14, kBlack, 1);
  c.text(ylabel, {l - 50, t - 8}, 14, kBlack, 0);
  c.text(title, {l + a.pw / 2, t - 12}, 15, kBlack, 1);
}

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

std::string lowerExtension(const std::string& path) {
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos) return "";
  std::string e = path.substr(dot + 1);
  for (auto& ch : e) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return e;
}

}  // namespace

std::vector<double> niceTicks(double lo, double hi, int target_count) {
  if (!(hi > lo)) hi = lo + 1.0;
  const double raw = (hi - lo) / std::max(1, target_count - 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * mag;
    if (step >= raw) break;
  }
  std::vector<double> ticks;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) {
    ticks.push_back(v);
  }
  if (ticks.size() < 2) ticks = {lo, hi};
  return ticks;
}

void writeTrajectoryPlot(const std::string& path, const TrajectoryPlotData& data) {
  if (data.gt.empty() || data.gt.size() != data.est_aligned.size() ||
      data.gt.size() != data.ate_translation.size()) {
    throw std::invalid_argument("writeTrajectoryPlot: empty or inconsistent data for '" + path +
                                "'");
  }
  const int w = 1200, h = 620;
  const std::string ext = lowerExtension(path);
  if (ext == "svg") {
    SvgCanvas c(w, h);
    render(c, data);
    writeFileAtomically(path, c.finish());
  } else if (ext == "png") {
    RasterCanvas c(w, h);
    render(c, data);
    std::vector<uchar> buf;
    if (!cv::imencode(".png", c.image(), buf)) {
      throw FileWriteError("PNG encoding failed for '" + path + "'");
    }
    AtomicFileWriter wtr(path);
    wtr.write(buf.data(), buf.size());
    wtr.commit();
  } else {
    throw std::invalid_argument("plot file '" + path + "' must end in .png or .svg");
  }
}

}  // namespace superodom
