// Sweep plots: per input, a box plot of the ATE (translation RMSE, mm) of each deployment over
// its seeds (box: quartiles, line: median, whiskers: min and max, dots: the jobs), PNG and SVG,
// drawn with the evaluation plots' canvas (core/eval/plot_canvas.h).
#pragma once

#include "core/sweep/results.h"

#include <string>
#include <vector>

namespace superodom::sweep {

// Writes <dir>/ate_<input>.png and .svg for every input with at least one ATE value; returns
// the paths written. Nothing is written when no job has an ATE.
std::vector<std::string> writeSweepPlots(const SweepResults& results, const std::string& dir);

}  // namespace superodom::sweep
