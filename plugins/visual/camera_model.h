// Camera models of the visual front end: pinhole with radial-tangential distortion
// (Brown-Conrady, as EuRoC/Kalibr "pinhole radtan") and the equidistant fisheye model
// (Kannala-Brandt, Kalibr "equidistant"). Coordinates: p_C in the camera frame C (z forward,
// x right, y down) [m]; pixels (u, v) with the origin at the centre of the top-left pixel.
//
// The back end works on undistorted normalised coordinates m = (x/z, y/z), so the camera model
// is needed once per tracked corner (undistortPixel) and for projecting LiDAR points (project).
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>

namespace superodom::visual {

struct CameraParams {
  enum class Model { kPinholeRadtan, kEquidistant };
  Model model = Model::kPinholeRadtan;
  int width = 0, height = 0;              // [px]
  double fx = 0, fy = 0, cx = 0, cy = 0;  // [px]
  // radtan: k1, k2, p1, p2. equidistant: k1, k2, k3, k4 (theta_d = theta (1 + k1 theta^2 + ...)).
  std::array<double, 4> distortion{0, 0, 0, 0};
};

class CameraModel {
 public:
  // Throws std::invalid_argument when the resolution or focal lengths are not positive.
  explicit CameraModel(const CameraParams& params);

  const CameraParams& params() const { return p_; }
  int width() const { return p_.width; }
  int height() const { return p_.height; }
  // Mean focal length [px]: converts a pixel noise sigma into normalised-plane units.
  double focal() const { return 0.5 * (p_.fx + p_.fy); }

  // Distorts undistorted normalised coordinates m into distorted normalised coordinates;
  // J (optional) = d distort / d m.
  Eigen::Vector2d distort(const Eigen::Vector2d& m, Eigen::Matrix2d* J = nullptr) const;

  // p_C -> pixel. Returns false when the point is not in front of the camera (z <= 1e-6 m).
  // J (optional) = d uv / d p_C (2x3).
  bool project(const Eigen::Vector3d& p_C, Eigen::Vector2d* uv,
               Eigen::Matrix<double, 2, 3>* J = nullptr) const;

  // Pixel -> undistorted normalised coordinates, by Gauss-Newton on distort(). Returns false
  // when the iteration does not converge (far outside the calibrated field of view).
  bool undistortPixel(const Eigen::Vector2d& uv, Eigen::Vector2d* m) const;

  // Pixel -> unit bearing in C (z > 0).
  bool unproject(const Eigen::Vector2d& uv, Eigen::Vector3d* bearing_C) const;

  bool inImage(const Eigen::Vector2d& uv, double border_px = 0.0) const {
    return uv.x() >= border_px && uv.y() >= border_px && uv.x() <= p_.width - 1 - border_px &&
           uv.y() <= p_.height - 1 - border_px;
  }

 private:
  CameraParams p_;
};

CameraParams::Model cameraModelFromName(const std::string& name);  // throws on unknown names

}  // namespace superodom::visual
