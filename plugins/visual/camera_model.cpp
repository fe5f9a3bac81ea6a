#include "camera_model.h"

#include <Eigen/LU>
#include <cmath>
#include <stdexcept>

namespace superodom::visual {

CameraModel::CameraModel(const CameraParams& params) : p_(params) {
  if (p_.width <= 0 || p_.height <= 0)
    throw std::invalid_argument("CameraModel: resolution must be positive, got " +
                                std::to_string(p_.width) + "x" + std::to_string(p_.height));
  if (!(p_.fx > 0) || !(p_.fy > 0))
    throw std::invalid_argument("CameraModel: focal lengths fx, fy must be positive");
  for (double d : p_.distortion)
    if (!std::isfinite(d)) throw std::invalid_argument("CameraModel: distortion not finite");
}

CameraParams::Model cameraModelFromName(const std::string& name) {
  if (name == "pinhole-radtan" || name == "pinhole") return CameraParams::Model::kPinholeRadtan;
  if (name == "equidistant" || name == "fisheye") return CameraParams::Model::kEquidistant;
  throw std::invalid_argument("unknown camera model '" + name +
                              "' (expected 'pinhole-radtan' or 'equidistant')");
}

Eigen::Vector2d CameraModel::distort(const Eigen::Vector2d& m, Eigen::Matrix2d* J) const {
  const double x = m.x(), y = m.y();
  const auto& d = p_.distortion;
  if (p_.model == CameraParams::Model::kPinholeRadtan) {
    const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3];
    const double r2 = x * x + y * y;
    const double radial = 1.0 + k1 * r2 + k2 * r2 * r2;
    const Eigen::Vector2d out(x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                              y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y);
    if (J) {
      const double drad_dr2 = k1 + 2 * k2 * r2;  // d radial / d r2; d r2/dx = 2x
      (*J)(0, 0) = radial + x * drad_dr2 * 2 * x + 2 * p1 * y + p2 * 6 * x;
      (*J)(0, 1) = x * drad_dr2 * 2 * y + 2 * p1 * x + p2 * 2 * y;
      (*J)(1, 0) = y * drad_dr2 * 2 * x + p1 * 2 * x + 2 * p2 * y;
      (*J)(1, 1) = radial + y * drad_dr2 * 2 * y + p1 * 6 * y + 2 * p2 * x;
    }
    return out;
  }
  // Equidistant: theta = atan(r), theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8),
  // m_d = (theta_d / r) m. Near the axis theta_d / r -> 1.
  const double r = std::sqrt(x * x + y * y);
  if (r < 1e-9) {
    if (J) J->setIdentity();
    return m;
  }
  const double th = std::atan(r), t2 = th * th;
  const double poly = 1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])));
  const double thd = th * poly;
  const double s = thd / r;
  if (J) {
    const double dthd_dth = 1 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])));
    const double dth_dr = 1.0 / (1.0 + r * r);
    const double ds_dr = (dthd_dth * dth_dr * r - thd) / (r * r);
    const Eigen::Vector2d dr_dm = m / r;
    *J = s * Eigen::Matrix2d::Identity() + m * (ds_dr * dr_dm.transpose());
  }
  return s * m;
}

bool CameraModel::project(const Eigen::Vector3d& p_C, Eigen::Vector2d* uv,
                          Eigen::Matrix<double, 2, 3>* J) const {
  if (!(p_C.z() > 1e-6)) return false;
  const double iz = 1.0 / p_C.z();
  const Eigen::Vector2d m(p_C.x() * iz, p_C.y() * iz);
  Eigen::Matrix2d Jd;
  const Eigen::Vector2d md = distort(m, J ? &Jd : nullptr);
  *uv = Eigen::Vector2d(p_.fx * md.x() + p_.cx, p_.fy * md.y() + p_.cy);
  if (J) {
    Eigen::Matrix<double, 2, 3> Jm;
    Jm << iz, 0, -p_C.x() * iz * iz, 0, iz, -p_C.y() * iz * iz;
    const Eigen::Matrix2d F = Eigen::Vector2d(p_.fx, p_.fy).asDiagonal();
    *J = F * Jd * Jm;
  }
  return true;
}

bool CameraModel::undistortPixel(const Eigen::Vector2d& uv, Eigen::Vector2d* m) const {
  const Eigen::Vector2d md((uv.x() - p_.cx) / p_.fx, (uv.y() - p_.cy) / p_.fy);
  Eigen::Vector2d x = md;  // the distortion is a small correction of the identity
  for (int it = 0; it < 30; ++it) {
    Eigen::Matrix2d J;
    const Eigen::Vector2d r = distort(x, &J) - md;
    if (r.squaredNorm() < 1e-22) break;
    const double det = J.determinant();
    if (!(std::abs(det) > 1e-12)) return false;
    x -= J.inverse() * r;
    if (!x.allFinite() || x.norm() > 1e3) return false;
  }
  if ((distort(x) - md).norm() > 1e-8) return false;
  *m = x;
  return true;
}

bool CameraModel::unproject(const Eigen::Vector2d& uv, Eigen::Vector3d* bearing_C) const {
  Eigen::Vector2d m;
  if (!undistortPixel(uv, &m)) return false;
  *bearing_C = Eigen::Vector3d(m.x(), m.y(), 1.0).normalized();
  return true;
}

}  // namespace superodom::visual
