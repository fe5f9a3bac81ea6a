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
      : vo_(host, parseVisualParams(params_json)) {
    // Deterministic and single-threaded inside one instance (the host runs instances in parallel).
    cv::setNumThreads(1);
  }
  void onImage(const std::string& sensor, const sod_image_frame& frame) override {
    vo_.onImage(sensor, frame);
  }
  void onPointCloud(const std::string& sensor, const sod_point_cloud& cloud) override {
    vo_.onPointCloud(sensor, cloud);
  }

 private:
  VisualOdometry vo_;
};

}  // namespace superodom::visual

SUPERODOM_REGISTER_PLUGIN(
    superodom::visual::VisualPlugin, "visual", "0.1.0",
    "visual-inertial odometry: KLT front end, LiDAR depth, sliding-window VIO back end",
    SOD_MEAS_IMAGE | SOD_MEAS_POINT_CLOUD, SOD_FACTOR_RELATIVE_POSE)
