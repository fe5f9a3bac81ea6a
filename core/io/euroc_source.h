// EuRoC MAV / ASL dataset folders (Burri et al., IJRR 2016): mav0/imu0/data.csv,
// mav0/cam{0,1}/data.csv + data/*.png and each sensor's sensor.yaml (Kalibr convention).
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/config/deployment.h"
#include "core/io/source.h"

namespace superodom {

// cfg.path: the mav0 folder or its parent. cfg.topics: folder name (imu0, cam0, cam1) -> sensor
// name; empty means imu0 -> "imu", cam0 -> "cam0", cam1 -> "cam1" for the folders present.
// Images are read as 8-bit grayscale (mono8). Throws SourceError: missing folder, malformed CSV
// row (file:line), missing image (file name, when it is due).
std::unique_ptr<Source> makeEurocSource(const SourceConfig& cfg,
                                        const std::map<std::string, double>& offsets_s);

struct EurocCameraCalibration {
  Extrinsic T_B_S;                     // camera pose in the body (IMU) frame, from T_BS
  std::string camera_model;            // "pinhole"
  std::array<double, 4> intrinsics{};  // fu, fv, cu, cv [px]
  std::string distortion_model;        // "radial-tangential" | "equidistant"
  std::vector<double> distortion;      // k1, k2, p1, p2 (radtan) or k1..k4 (equidistant)
  uint32_t width = 0, height = 0;      // [px]
  double rate_hz = 0.0;
};

// `folder` is a camera folder (e.g. .../mav0/cam0) holding sensor.yaml. Throws SourceError.
EurocCameraCalibration readEurocCamera(const std::string& folder);
// `folder` is the IMU folder (.../mav0/imu0) holding sensor.yaml. Throws SourceError.
ImuNoise readEurocImuNoise(const std::string& folder);

}  // namespace superodom
