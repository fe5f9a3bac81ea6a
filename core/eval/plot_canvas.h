// The drawing layer of the evaluation plots: one drawing description, two back ends (PNG
// rasterised with OpenCV's drawing functions, SVG written as text), and the axes with "nice"
// ticks. Shared by the trajectory plot of `superodom eval` and the sweep plots.
#pragma once

#include <opencv2/core.hpp>

#include <functional>
#include <string>
#include <vector>

namespace superodom::plot {

struct Rgb {
  int r, g, b;
};
inline constexpr Rgb kBlack{0, 0, 0};
inline constexpr Rgb kGrid{220, 220, 220};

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
  SvgCanvas(int w, int h);
  void polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) override;
  void text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) override;
  std::string finish() const;

 private:
  std::string out_;
};

class RasterCanvas : public Canvas {
 public:
  RasterCanvas(int w, int h);
  void polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) override;
  void text(const std::string& s, cv::Point2d at, double size, Rgb c, int anchor) override;
  const cv::Mat& image() const { return img_; }

 private:
  cv::Mat img_;
};

// A rectangular plot area mapping data coordinates to pixels.
struct Axes {
  double px0, py0, pw, ph;  // pixel rectangle (top-left, size)
  double x0, x1, y0, y1;    // data range
  cv::Point2d map(double x, double y) const {
    return {px0 + (x - x0) / (x1 - x0) * pw, py0 + ph - (y - y0) / (y1 - y0) * ph};
  }
};

// "Nice" axis ticks (1, 2, 5 x 10^k spacing) covering [lo, hi]; at least 2 ticks.
std::vector<double> niceTicks(double lo, double hi, int target_count = 6);
// A tick value with as many decimals as the tick step needs.
std::string tickLabel(double v, double step);
// Frame, grid, ticks with labels, axis labels and title. x_ticks = false leaves the x axis
// without numeric ticks (for categorical axes the caller labels).
void drawAxes(Canvas& c, const Axes& a, const std::string& xlabel, const std::string& ylabel,
              const std::string& title, bool x_ticks = true);

// Lower-case extension of a path without the dot ("" when none).
std::string lowerExtension(const std::string& path);
// Renders with `draw` into `path` (.png or .svg, by extension) atomically. Throws
// std::invalid_argument for another extension, FileWriteError on I/O failure.
void writeCanvas(const std::string& path, int width, int height,
                 const std::function<void(Canvas&)>& draw);

}  // namespace superodom::plot
