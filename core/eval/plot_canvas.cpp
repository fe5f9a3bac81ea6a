#include "core/eval/plot_canvas.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/io/atomic_file.h"

namespace superodom::plot {
namespace {

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.2f", v);
  return b;
}

std::string color(Rgb c) {
  char b[16];
  std::snprintf(b, sizeof(b), "#%02x%02x%02x", c.r, c.g, c.b);
  return b;
}

std::string escape(const std::string& s) {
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

}  // namespace

SvgCanvas::SvgCanvas(int w, int h) {
  out_ =
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" "
      "width=\"" +
      std::to_string(w) + "\" height=\"" + std::to_string(h) + "\" viewBox=\"0 0 " +
      std::to_string(w) + " " + std::to_string(h) + "\">\n" +
      "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
}

void SvgCanvas::polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) {
  if (pts.size() < 2) return;
  out_ += "<polyline fill=\"none\" stroke=\"" + color(c) + "\" stroke-width=\"" + num(width) +
          "\"" + (dashed ? " stroke-dasharray=\"4,3\"" : "") + " points=\"";
  for (const auto& p : pts) out_ += num(p.x) + "," + num(p.y) + " ";
  out_ += "\"/>\n";
}

void SvgCanvas::text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) {
  static const char* kAnchor[] = {"start", "middle", "end"};
  out_ += "<text x=\"" + num(at.x) + "\" y=\"" + num(at.y) + "\" font-family=\"sans-serif\" " +
          "font-size=\"" + num(size) + "\" fill=\"" + color(c) + "\" text-anchor=\"" +
          kAnchor[anchor] + "\">" + escape(s) + "</text>\n";
}

std::string SvgCanvas::finish() const { return out_ + "</svg>\n"; }

RasterCanvas::RasterCanvas(int w, int h) : img_(h, w, CV_8UC3, cv::Scalar(255, 255, 255)) {}

void RasterCanvas::polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) {
  const cv::Scalar col(c.b, c.g, c.r);
  const int w = std::max(1, static_cast<int>(std::lround(width)));
  for (size_t i = 1; i < pts.size(); ++i) {
    if (dashed && i % 2 == 0) continue;
    cv::line(img_, pts[i - 1], pts[i], col, w, cv::LINE_AA);
  }
}

void RasterCanvas::text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) {
  const double scale = size / 30.0;  // Hershey simplex is ~30 px tall at scale 1
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
  const double x = at.x - (anchor == 1 ? sz.width / 2.0 : anchor == 2 ? sz.width : 0.0);
  cv::putText(img_, s, cv::Point(static_cast<int>(x), static_cast<int>(at.y)),
              cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(c.b, c.g, c.r), 1, cv::LINE_AA);
}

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

std::string tickLabel(double v, double step) {
  const int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  char b[32];
  std::snprintf(b, sizeof(b), "%.*f", decimals, std::abs(v) < 1e-12 * step ? 0.0 : v);
  return b;
}

void drawAxes(Canvas& c, const Axes& a, const std::string& xlabel, const std::string& ylabel,
              const std::string& title, bool x_ticks) {
  const auto xt = niceTicks(a.x0, a.x1), yt = niceTicks(a.y0, a.y1);
  const double xs = xt.size() > 1 ? xt[1] - xt[0] : 1.0, ys = yt.size() > 1 ? yt[1] - yt[0] : 1.0;
  for (double x : xt) {
    if (!x_ticks) break;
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

std::string lowerExtension(const std::string& path) {
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos) return "";
  std::string e = path.substr(dot + 1);
  for (auto& ch : e) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return e;
}

void writeCanvas(const std::string& path, int width, int height,
                 const std::function<void(Canvas&)>& draw) {
  const std::string ext = lowerExtension(path);
  if (ext == "svg") {
    SvgCanvas c(width, height);
    draw(c);
    writeFileAtomically(path, c.finish());
  } else if (ext == "png") {
    RasterCanvas c(width, height);
    draw(c);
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

}  // namespace superodom::plot
