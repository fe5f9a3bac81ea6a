// The "visual" plugin module: visual-inertial odometry (paper sec. IV-C) behind the C ABI.
// Consumes images (mono or stereo); emits RELATIVE_POSE factors between keyframes.
#include <superodom/plugin.hpp>

#include <memory>
#include <opencv2/core.hpp>

#include "visual_odometry.h"

namespace superodom::visual {

class VisualPlugin : public Plugin {
 public:
  VisualPlugin(const Host& host, const std::string& params_json)
      : host_(host), vo_(host, parseVisualParams(params_json)) {
    // Deterministic and single-threaded inside one instance (the host runs instances in parallel).
    cv::setNumThreads(1);
  }
  void stop() override {
    // One summary line per run (report.json has the factor counts, not these).
    const auto& c = vo_.counters();
    host_.info("visual: " + std::to_string(c.frames) + " frames (" +
               std::to_string(c.failed_frames) + " unusable), " + std::to_string(c.keyframes) +
               " keyframes, " + std::to_string(c.factors) + " factors (" +
               std::to_string(c.aligned_factors) + " on LiDAR stamps, " +
               std::to_string(c.held_factors) + " held while re-initialising), " +
               std::to_string(c.sweeps) + " sweeps, " + std::to_string(c.depth_priors) +
               " feature depths");
  }
  void onImage(const std::string& sensor, const sod_image_frame& frame) override {
    vo_.onImage(sensor, frame);
  }
  void onPointCloud(const std::string& sensor, const sod_point_cloud& cloud) override {
    vo_.onPointCloud(sensor, cloud);
  }

 private:
  Host host_;
  VisualOdometry vo_;
};

}  // namespace superodom::visual

SUPERODOM_REGISTER_PLUGIN(
    superodom::visual::VisualPlugin, "visual", "0.1.0",
    "visual-inertial odometry: KLT front end, LiDAR depth, sliding-window VIO back end",
    SOD_MEAS_IMAGE | SOD_MEAS_POINT_CLOUD, SOD_FACTOR_RELATIVE_POSE)
