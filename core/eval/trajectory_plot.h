// Evaluation plots: a top view (x-y, equal aspect) of the ground truth and the aligned estimate,
// and the absolute translation error over time. One drawing description, two back ends: PNG
// rasterised with OpenCV's drawing functions, SVG written as text. Both go through
// atomic_file.h.
#pragma once

#include <string>
#include <vector>

#include "core/io/trajectory_io.h"

namespace superodom {

struct TrajectoryPlotData {
  std::string title;
  std::vector<StampedPose> gt;           // associated ground truth
  std::vector<StampedPose> est_aligned;  // associated, aligned estimate
  std::vector<double> ate_translation;   // per pose [m], same length as gt
};

// "Nice" axis ticks (1, 2, 5 x 10^k spacing) covering [lo, hi]; at least 2 ticks.
std::vector<double> niceTicks(double lo, double hi, int target_count = 6);

// Writes the plot; the format follows the extension (.png or .svg, case-insensitive). Throws
// std::invalid_argument for another extension or empty data, FileWriteError on I/O failure.
void writeTrajectoryPlot(const std::string& path, const TrajectoryPlotData& data);

}  // namespace superodom
