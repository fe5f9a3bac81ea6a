#include "core/eval/eval_command.h"

#include <algorithm>

#include <cctype>
#include <cmath>
#include <cstdio>
#include <exception>
#include <nlohmann/json.hpp>

#include "core/eval/bag_trajectory.h"
#include "core/eval/trajectory_eval.h"
#include "core/eval/trajectory_plot.h"
#include "core/io/output_set.h"
#include "core/io/trajectory_io.h"

namespace superodom {
namespace {

std::string fileName(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

bool endsWithCsv(const std::string& p) {
  if (p.size() < 4) return false;
  std::string e = p.substr(p.size() - 4);
  for (auto& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e == ".csv";
}

// TUM is the estimate format of every format except kitti; a .csv file is read as EuRoC.
std::vector<StampedPose> readFor(const std::string& path, const std::string& format, bool is_gt,
                                 const std::string& times) {
  // A run's output directory whose publication was interrupted mixes two runs' files.
  const auto slash = path.find_last_of('/');
  const std::string problem =
      outputSetProblem(slash == std::string::npos ? "." : path.substr(0, slash + 1));
  if (!problem.empty()) throw std::invalid_argument(path + ": " + problem);
  if (format == "kitti") return readKittiTrajectory(path, times);
  if (format == "euroc" && (is_gt || endsWithCsv(path))) return readEurocGroundTruth(path);
  if (format == "tum" || format == "euroc") {
    return endsWithCsv(path) ? readEurocGroundTruth(path) : readTumTrajectory(path);
  }
  throw std::invalid_argument("unknown --format '" + format + "' (expected tum, kitti or euroc)");
}

// A trajectory as read: the poses and, for a KITTI file, its rotation matrices as written (evo
// evaluates those, not their projection onto SO(3)).
struct Loaded {
  std::vector<StampedPose> poses;
  std::vector<Eigen::Matrix3d> raw_rotations;
  bool kitti_file = false;
};

Loaded load(const std::string& text, const std::string& format, bool is_gt,
            const std::string& times) {
  Loaded l;
  if (const auto spec = parseBagTrajectorySpec(text)) {
    l.poses = readBagTrajectory(*spec);
  } else if (format == "kitti") {
    l.poses = readKittiTrajectory(text, times, &l.raw_rotations);
    l.kitti_file = true;
  } else {
    l.poses = readFor(text, format, is_gt, times);
  }
  return l;
}

PoseMatrix matrixOf(const Loaded& l, size_t i) {
  PoseMatrix m;
  m.R = l.raw_rotations.empty() ? l.poses[i].q.toRotationMatrix() : l.raw_rotations[i];
  m.p = l.poses[i].p;
  return m;
}

nlohmann::json statsJson(const ErrorStats& s) {
  return {{"count", s.count}, {"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median},
          {"std", s.std},     {"min", s.min},   {"max", s.max}};
}

std::string statsRow(const char* name, const ErrorStats& s) {
  char b[256];
  std::snprintf(b, sizeof(b), "%-22s %10.6f %10.6f %10.6f %10.6f %10.6f %10.6f\n", name, s.rmse,
                s.mean, s.median, s.std, s.min, s.max);
  return b;
}

}  // namespace

int runEval(const EvalOptions& o, std::ostream& out, std::ostream& err) {
  try {
    if (o.est.empty() || o.gt.empty()) {
      throw std::invalid_argument("both --est and --gt are required");
    }
    const AlignmentMode mode = parseAlignmentMode(o.align);
    RpeOptions rpe_opt;
    if (o.rpe_unit == "m") {
      rpe_opt.unit = RpeUnit::kMeters;
    } else if (o.rpe_unit == "f" || o.rpe_unit == "frames") {
      rpe_opt.unit = RpeUnit::kFrames;
    } else {
      throw std::invalid_argument("unknown --rpe-unit '" + o.rpe_unit + "' (expected m or f)");
    }
    if (!(o.rpe_delta > 0.0)) throw std::invalid_argument("--rpe-delta must be > 0");
    if (rpe_opt.unit == RpeUnit::kFrames && o.rpe_delta != std::floor(o.rpe_delta)) {
      throw std::invalid_argument("--rpe-delta in frames must be a whole number");
    }
    if (!(o.rpe_delta_tol >= 0.0)) throw std::invalid_argument("--rpe-delta-tol must be >= 0");
    rpe_opt.delta = o.rpe_delta;
    rpe_opt.all_pairs = o.rpe_all_pairs;
    rpe_opt.pairs_from_reference = o.rpe_pairs_from_reference;
    rpe_opt.delta_tol = o.rpe_delta_tol;
    if (!(o.max_time_diff >= 0.0)) throw std::invalid_argument("max time difference must be >= 0");

    const Loaded est_in = load(o.est, o.format, false, o.gt_times);
    const Loaded gt_in = load(o.gt, o.format, true, o.gt_times);
    const auto& est_all = est_in.poses;
    const auto& gt_all = gt_in.poses;

    std::vector<StampedPose> est, gt;
    std::vector<PoseMatrix> est_m, gt_m;  // the same poses as matrices, for the RPE
    auto keep = [&](size_t ie, size_t ig) {
      est.push_back(est_all[ie]);
      gt.push_back(gt_all[ig]);
      est_m.push_back(matrixOf(est_in, ie));
      gt_m.push_back(matrixOf(gt_in, ig));
    };
    if (est_in.kitti_file && gt_in.kitti_file) {
      // KITTI poses carry no stamps of their own: pose i of one file is pose i of the other.
      if (est_all.size() != gt_all.size()) {
        throw std::invalid_argument("kitti files must have the same number of poses (" + o.est +
                                    ": " + std::to_string(est_all.size()) + ", " + o.gt + ": " +
                                    std::to_string(gt_all.size()) + ")");
      }
      for (size_t i = 0; i < est_all.size(); ++i) keep(i, i);
    } else {
      for (const auto& [ie, ig] : associateByTime(est_all, gt_all, o.max_time_diff)) keep(ie, ig);
    }
    const size_t need = mode == AlignmentMode::kPosYaw ? 2 : mode == AlignmentMode::kNone ? 1 : 3;
    if (est.size() < need) {
      err << "eval: only " << est.size() << " of " << est_all.size() << " estimate poses match a "
          << "ground-truth stamp within " << o.max_time_diff << " s (need " << need
          << "); check that both files use the same clock\n";
      return 2;
    }
    if (o.horizontal) {
      for (auto& p : est) p.p.z() = 0.0;
      for (auto& p : gt) p.p.z() = 0.0;
      for (auto& p : est_m) p.p.z() = 0.0;
      for (auto& p : gt_m) p.p.z() = 0.0;
    }
    std::vector<Eigen::Vector3d> pe, pg;
    for (size_t i = 0; i < est.size(); ++i) {
      pe.push_back(est[i].p);
      pg.push_back(gt[i].p);
    }
    const Alignment a = computeAlignment(pe, pg, mode);
    const auto est_aligned = applyAlignment(a, est);
    const AteResult ate = computeAte(est_aligned, gt);
    const RpeResult rpe = computeRpe(applyAlignment(a, est_m), gt_m, rpe_opt);
    const double gt_len = pathLength(gt);

    if (!o.plot.empty()) {
      TrajectoryPlotData pd;
      pd.title = fileName(o.est) + " vs " + fileName(o.gt) + " (align " + o.align + ")";
      pd.gt = gt;
      pd.est_aligned = est_aligned;
      pd.ate_translation = ate.translation_errors;
      writeTrajectoryPlot(o.plot, pd);
    }

    // A position-only reference (e.g. a GNSS track from gnss-track) has identity orientations:
    // rotation errors against it would measure the estimate's attitude, not an error.
    const bool gt_has_orientation = std::any_of(gt.begin(), gt.end(), [](const StampedPose& p) {
      return p.q.angularDistance(Eigen::Quaterniond::Identity()) > 1e-9;
    });
    const Eigen::Quaterniond qa(a.R);
    if (o.json) {
      nlohmann::json j;
      j["est"] = o.est;
      j["gt"] = o.gt;
      j["format"] = o.format;
      j["poses_est"] = est_all.size();
      j["poses_gt"] = gt_all.size();
      j["matched"] = est.size();
      j["horizontal"] = o.horizontal;
      j["path_length_gt_m"] = gt_len;
      j["alignment"] = {{"mode", o.align},
                        {"scale", a.s},
                        {"translation", {a.t.x(), a.t.y(), a.t.z()}},
                        {"rotation_xyzw", {qa.x(), qa.y(), qa.z(), qa.w()}}};
      j["ate"] = {{"translation_m", statsJson(ate.translation)},
                  {"rotation_deg",
                   gt_has_orientation ? statsJson(ate.rotation_deg) : nlohmann::json(nullptr)}};
      j["rpe"] = {{"delta", o.rpe_delta},
                  {"unit", o.rpe_unit},
                  {"pairs", rpe.pairs.size()},
                  {"all_pairs", o.rpe_all_pairs},
                  {"pairs_from", o.rpe_pairs_from_reference ? "ground_truth" : "estimate"},
                  {"delta_tol", o.rpe_delta_tol},
                  {"translation_m", statsJson(rpe.translation)},
                  {"rotation_deg",
                   gt_has_orientation ? statsJson(rpe.rotation_deg) : nlohmann::json(nullptr)}};
      j["ground_truth_has_orientation"] = gt_has_orientation;
      if (!o.plot.empty()) j["plot"] = o.plot;
      out << j.dump(2) << "\n";
    } else {
      char b[512];
      std::snprintf(b, sizeof(b),
                    "estimate     %s (%zu poses)\nground truth %s (%zu poses)\nmatched      %zu "
                    "poses, ground-truth path %.3f m\nalignment    %s, scale %.6f%s\n\n",
                    o.est.c_str(), est_all.size(), o.gt.c_str(), gt_all.size(), est.size(), gt_len,
                    o.align.c_str(), a.s, o.horizontal ? " (horizontal: x-y plane only)" : "");
      out << b;
      out << "metric                       rmse       mean     median        std        min"
             "        max\n";
      out << statsRow("ATE trans [m]", ate.translation);
      if (gt_has_orientation) out << statsRow("ATE rot [deg]", ate.rotation_deg);
      std::snprintf(b, sizeof(b), "RPE trans [m] /%g%s", o.rpe_delta, o.rpe_unit.c_str());
      out << statsRow(b, rpe.translation);
      std::snprintf(b, sizeof(b), "RPE rot [deg] /%g%s", o.rpe_delta, o.rpe_unit.c_str());
      if (gt_has_orientation) out << statsRow(b, rpe.rotation_deg);
      if (!gt_has_orientation)
        out << "(the ground truth has no orientation: rotation errors are not reported)\n";
      out << "(RPE over " << rpe.pairs.size()
          << (o.rpe_all_pairs ? " pairs, all" : " consecutive pairs");
      if (rpe_opt.unit == RpeUnit::kMeters) {
        out << ", path lengths of the "
            << (o.rpe_pairs_from_reference ? "ground truth" : "aligned estimate");
      }
      out << ")\n";
      if (!o.plot.empty()) out << "plot written to " << o.plot << "\n";
    }
    return 0;
  } catch (const std::exception& e) {
    err << "eval: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace superodom
