// Wheel slip on a simulated ground drive, end to end through the CLI as a user runs it:
// `superodom simulate --wheel-slip` writes an IMU + wheel bag whose wheels spin (report 2.5x the
// true forward speed) over a 3 s stretch while the IMU and the ground truth follow the true
// motion; `superodom run configs/sim_wheel.json` fuses it with the real estimator and the wheel
// plugin. Proves (issue 6, "slip test on simulated data"):
//  (a) the wheel plugin reports DEGRADED ("wheel slip") inside the stretch and OK after it, and
//      never on the same drive without slip; also for a skid (wheels report a turn, no spin);
//  (b) the estimate is not dragged: with slip detection on, the position error at the end of the
//      stretch and the ATE stay close to the no-slip run; with `slip/enabled: false` they are
//      clearly larger.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/eval/trajectory_eval.h"
#include "core/io/trajectory_io.h"
#include "tests/cli/run_command.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using superodom::StampedPose;

const std::string kBin = std::string(SUPERODOM_BINARY_DIR) + "/bin/superodom";
const std::string kConfig = std::string(SUPERODOM_SOURCE_DIR) + "/configs/sim_wheel.json";

// The drive: 16 s of the hand-carried ground motion in the courtyard (2 s at rest, then about
// 1.2 m/s), seed 3; the wheels spin over [6, 9) s of trajectory time.
constexpr double kDurationS = 16.0;
constexpr double kSlipT0 = 6.0, kSlipT1 = 9.0, kSlipFactor = 2.5;
constexpr int64_t kRunStartNs = 1600000000000000000LL;  // the simulator's time zero

using Result = superodom::test::CommandResult;

Result run(const std::string& args) { return superodom::test::runCommand(kBin + " " + args); }

double stampS(double t_traj) { return (kRunStartNs + static_cast<int64_t>(t_traj * 1e9)) * 1e-9; }

struct Scored {
  json report;
  double stretch_rpe_m = 0.0;     // translation error of the motion estimated over the stretch [m]
  double slip_end_error_m = 0.0;  // |p_gt - p_est| at the end of the stretch, SE(3)-aligned [m]
  double ate_rmse_m = 0.0;        // trajectory.tum against the truth, SE(3)-aligned [m]
};

// Runs configs/sim_wheel.json (with slip detection on or off) on `bag` and scores its IMU-rate
// output (trajectory.tum, what a real-time consumer receives) against the truth:
//  - stretch RPE: the relative pose error E = (Q_0^-1 Q_1)^-1 (P_0^-1 P_1) between the start and
//    the end of the stretch (Sturm et al. 2012), i.e. how wrong the motion estimated during the
//    slip is; needs no alignment, so nothing done during the stretch can be aligned away;
//  - the position error at the end of the stretch and the ATE rmse, both after the SE(3)
//    alignment of the whole run, as `superodom eval --align se3`.
Scored runAndScore(const std::string& dir, const std::string& bag, bool slip_detection,
                   const std::vector<StampedPose>& gt) {
  std::ifstream in(kConfig);
  json cfg = json::parse(in);
  cfg["plugins"][0]["params"]["slip"]["enabled"] = slip_detection;
  const std::string cfg_path = dir + "/sim_wheel.json";
  std::ofstream(cfg_path) << cfg.dump(2);
  const Result r = run("run " + cfg_path + " --input " + bag + " --out " + dir + " --quiet");
  if (r.status != 0) throw std::runtime_error("superodom run failed: " + r.output);
  Scored s;
  s.report = json::parse(std::ifstream(dir + "/report.json"));
  const std::vector<StampedPose> est = superodom::readTumTrajectory(dir + "/trajectory.tum");
  const auto pairs = superodom::associateByTime(est, gt, 1e-3);
  if (pairs.size() < 4000) throw std::runtime_error("too few associated poses");
  std::vector<StampedPose> e, g;
  std::vector<Eigen::Vector3d> pe, pg;
  size_t k0 = 0, k1 = 0;
  for (const auto& [i, j] : pairs) {
    if (est[i].t * 1e-9 < stampS(kSlipT0)) k0 = e.size() + 1;
    if (est[i].t * 1e-9 < stampS(kSlipT1)) k1 = e.size() + 1;
    e.push_back(est[i]);
    g.push_back(gt[j]);
    pe.push_back(est[i].p);
    pg.push_back(gt[j].p);
  }
  if (k0 == 0 || k1 >= e.size()) throw std::runtime_error("the stretch is not covered");
  const auto relative = [](const StampedPose& a, const StampedPose& b) {
    return Eigen::Vector3d(a.q.conjugate() * (b.p - a.p));  // P_0^-1 P_1, translation
  };
  const auto relativeQ = [](const StampedPose& a, const StampedPose& b) {
    return Eigen::Quaterniond(a.q.conjugate() * b.q);
  };
  // E's translation: R_gt_rel^T (t_est_rel - t_gt_rel).
  s.stretch_rpe_m =
      (relativeQ(g[k0], g[k1]).conjugate() * (relative(e[k0], e[k1]) - relative(g[k0], g[k1])))
          .norm();
  const superodom::Alignment se3 =
      superodom::computeAlignment(pe, pg, superodom::AlignmentMode::kSe3);
  s.slip_end_error_m = (g[k1].p - se3.apply(e[k1].p)).norm();
  s.ate_rmse_m = superodom::computeAte(superodom::applyAlignment(se3, e), g).translation.rmse;
  return s;
}

// The wheel plugin's own health reports ("wheel slip: ...", "wheel: consistent ..."). The core
// files its gate decisions about the plugin's factors under the same module name; those are not
// the slip detector's.
std::vector<json> wheelEvents(const json& report) {
  std::vector<json> out;
  for (const auto& ev : report["health_events"]) {
    if (ev["module"] == "wheel" && ev["reason"].get<std::string>().rfind("wheel", 0) == 0)
      out.push_back(ev);
  }
  return out;
}

std::string simulateBag(const std::string& dir, const std::string& slip) {
  const std::string bag = dir + "/sim.bag";
  std::ostringstream args;
  args << "simulate --scenario courtyard --duration " << kDurationS
       << " --seed 3 --no-lidar --no-camera --no-gnss --wheel-slip " << slip << " --out " << bag
       << " --gt " << dir << "/gt.tum";
  const Result r = run(args.str());
  if (r.status != 0) throw std::runtime_error("simulate failed: " + r.output);
  return bag;
}

std::string tempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("superodom_wheel_slip_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

// The same drive three times: no slip (detection on), the slip `spec` with detection on, and
// with `slip/enabled: false`.
struct Trio {
  Scored clean, on, off;
};

Trio runTrio(const std::string& name, const std::string& spec) {
  const std::string clean_dir = tempDir(name + "_clean"), slip_dir = tempDir(name + "_slip");
  const std::string clean_bag = simulateBag(clean_dir, "none");
  const std::string slip_bag = simulateBag(slip_dir, spec);
  // Same seed: the truth is the same for both bags.
  const std::vector<StampedPose> gt = superodom::readTumTrajectory(clean_dir + "/gt.tum");
  EXPECT_EQ(gt.size(), superodom::readTumTrajectory(slip_dir + "/gt.tum").size());
  for (const std::string& d : {clean_dir + "/on", slip_dir + "/on", slip_dir + "/off"})
    fs::create_directories(d);
  Trio t;
  t.clean = runAndScore(clean_dir + "/on", clean_bag, true, gt);
  t.on = runAndScore(slip_dir + "/on", slip_bag, true, gt);
  t.off = runAndScore(slip_dir + "/off", slip_bag, false, gt);
  std::printf("--wheel-slip %s\n", spec.c_str());
  std::printf("                        stretch RPE [m]  slip-end error [m]  ATE rmse [m]\n");
  for (const auto& [label, r] :
       {std::pair<const char*, const Scored*>{"no slip, detection on ", &t.clean},
        {"slip,    detection on ", &t.on},
        {"slip,    detection off", &t.off}}) {
    std::printf("%s     %8.3f          %8.3f        %8.3f\n", label, r->stretch_rpe_m,
                r->slip_end_error_m, r->ate_rmse_m);
  }
  for (const auto& e : wheelEvents(t.on.report)) {
    std::printf("wheel health %.3f s %s: %s\n", e["t"].get<double>() - kRunStartNs * 1e-9,
                e["state"].get<std::string>().c_str(), e["reason"].get<std::string>().c_str());
  }
  return t;
}

// (a) Health: no alarm on the clean drive or with detection off; DEGRADED ("wheel slip") within
// the stretch's first half second, and OK again within 1.5 s after it, for good.
void expectDetectedInTheStretch(const Trio& t) {
  for (const auto& ev : wheelEvents(t.clean.report))
    EXPECT_NE(ev["state"], "degraded") << "false slip alarm: " << ev.dump();
  for (const auto& e : wheelEvents(t.off.report)) EXPECT_NE(e["state"], "degraded") << e.dump();
  const std::vector<json> ev = wheelEvents(t.on.report);
  ASSERT_GE(ev.size(), 2u) << t.on.report["health_events"].dump(2);
  const json& first = ev.front();
  EXPECT_EQ(first["state"], "degraded");
  EXPECT_NE(first["reason"].get<std::string>().find("wheel slip"), std::string::npos);
  // A factor ends 0.1 s after it starts: the first one that overlaps the stretch may flag it.
  EXPECT_GE(first["t"].get<double>(), stampS(kSlipT0));
  EXPECT_LE(first["t"].get<double>(), stampS(kSlipT0 + 0.5));
  const json& last = ev.back();
  EXPECT_EQ(last["state"], "ok") << last.dump();
  // After `recovery_factors` (5) consistent factors, i.e. about 0.5 s after the stretch.
  EXPECT_GE(last["t"].get<double>(), stampS(kSlipT1));
  EXPECT_LE(last["t"].get<double>(), stampS(kSlipT1 + 1.5));
}

TEST(WheelSimSlip, SpinningWheelsAreDetectedAndDoNotDragTheEstimate) {
  std::ostringstream spec;
  spec << kSlipT0 << ":" << kSlipT1 << ":" << kSlipFactor;
  const Trio t = runTrio("spin", spec.str());
  expectDetectedInTheStretch(t);
  // (b) Not dragged. Thresholds from the measured figures with margin; the figures as measured
  // at two states of the core (seed 3; no slip / slip with detection / slip without):
  //   stretch RPE     0.48 / 0.53 / 17.7 m   and  0.23 / 0.65 /  7.2 m
  //   slip-end error  0.09 / 0.53 / 24.7 m   and  0.32 / 0.26 / 15.2 m
  //   ATE rmse        0.26 / 0.37 / 49.9 m   and  0.25 / 0.27 / 37.6 m
  EXPECT_LT(t.clean.ate_rmse_m, 0.4);
  // While the wheels are distrusted (3.5 s, 4.2 m) the IMU carries the velocity alone: the
  // stretch's motion is then IMU dead reckoning, worse than with trusted wheels but metres
  // better than with spinning ones.
  EXPECT_LT(t.on.stretch_rpe_m, 1.0);
  EXPECT_LT(t.on.slip_end_error_m, 0.8);
  EXPECT_LT(t.on.ate_rmse_m, t.clean.ate_rmse_m + 0.25);
  // Without detection the 5.4 m the wheels invent (1.8 m/s x 3 s) reach the estimate.
  EXPECT_GT(t.off.stretch_rpe_m, t.on.stretch_rpe_m + 2.0);
  EXPECT_GT(t.off.slip_end_error_m, t.on.slip_end_error_m + 2.0);
  EXPECT_GT(t.off.ate_rmse_m, 4.0 * t.on.ate_rmse_m);
}

TEST(WheelSimSlip, SkidThatTurnsOnlyTheWheelsIsDetected) {
  // The wheels report the true speed but 0.3 rad/s of turn the body does not make (0.9 rad
  // over the stretch); the gyro sees no such turn.
  std::ostringstream spec;
  spec << kSlipT0 << ":" << kSlipT1 << ":1:0.3";
  const Trio t = runTrio("skid", spec.str());
  expectDetectedInTheStretch(t);
  // Measured: stretch RPE 0.23 / 0.58 / 0.62 m, ATE 0.25 / 0.25 / 0.33 m. Without detection the
  // core's own Mahalanobis gate already rejects most of these factors (the gyro pins the yaw), so
  // here the detector is proved by its health report, not by a large accuracy gap.
  EXPECT_LT(t.on.stretch_rpe_m, 1.0);
  EXPECT_LT(t.on.ate_rmse_m, t.clean.ate_rmse_m + 0.25);
  EXPECT_LE(t.on.ate_rmse_m, t.off.ate_rmse_m);
}

}  // namespace
