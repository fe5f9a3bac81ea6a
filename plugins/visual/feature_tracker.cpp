#include "feature_tracker.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <stdexcept>
#include <string>

namespace superodom::visual {

FeatureTracker::FeatureTracker(const FrontEndParams& params, const CameraModel& cam0)
    : p_(params), cam0_(cam0) {
  if (p_.max_features < 8) throw std::invalid_argument("front_end.max_features must be >= 8");
  if (p_.grid_cols < 1 || p_.grid_rows < 1)
    throw std::invalid_argument("front_end grid must have at least one cell");
}

void FeatureTracker::reset() {
  prev_pyramid_.clear();
  features_.clear();
}

Eigen::Vector2d FeatureTracker::idealPixel(const Eigen::Vector2d& m) const {
  // Undistorted coordinates scaled by the focal length: RANSAC thresholds stay in pixels.
  const auto& c = cam0_.params();
  return Eigen::Vector2d(c.fx * m.x() + c.cx, c.fy * m.y() + c.cy);
}

const std::vector<TrackedFeature>& FeatureTracker::track(const cv::Mat& gray) {
  if (gray.type() != CV_8UC1 || gray.cols != cam0_.width() || gray.rows != cam0_.height())
    throw std::invalid_argument("FeatureTracker::track: expected a " +
                                std::to_string(cam0_.width()) + "x" +
                                std::to_string(cam0_.height()) + " 8-bit mono image, got " +
                                std::to_string(gray.cols) + "x" + std::to_string(gray.rows));
  stats_ = FrontEndStats{};
  const cv::Size win(p_.klt_window_px, p_.klt_window_px);
  std::vector<cv::Mat>& pyramid = spare_pyramid_;  // the buffers of two frames ago
  cv::buildOpticalFlowPyramid(gray, pyramid, win, p_.klt_pyramid_levels);

  if (!prev_pyramid_.empty() && !features_.empty()) {
    std::vector<cv::Point2f> prev_pts, cur_pts, back_pts;
    for (const auto& f : features_) prev_pts.emplace_back(f.px.x(), f.px.y());
    std::vector<uchar> st, st_back;
    std::vector<float> err;
    // 20 iterations to 0.03 px: the forward-backward check (1 px) catches what does not converge.
    const cv::TermCriteria crit(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.03);
    cv::calcOpticalFlowPyrLK(prev_pyramid_, pyramid, prev_pts, cur_pts, st, err, win,
                             p_.klt_pyramid_levels, crit);
    back_pts = prev_pts;
    cv::calcOpticalFlowPyrLK(pyramid, prev_pyramid_, cur_pts, back_pts, st_back, err, win,
                             p_.klt_pyramid_levels, crit, cv::OPTFLOW_USE_INITIAL_FLOW);
    std::vector<TrackedFeature> kept;
    std::vector<cv::Point2f> ideal_prev, ideal_cur;
    for (size_t i = 0; i < features_.size(); ++i) {
      const Eigen::Vector2d uv(cur_pts[i].x, cur_pts[i].y);
      Eigen::Vector2d m;
      const bool ok = st[i] && st_back[i] &&
                      cv::norm(back_pts[i] - prev_pts[i]) <= p_.forward_backward_px &&
                      cam0_.inImage(uv, p_.border_px) && cam0_.undistortPixel(uv, &m);
      if (!ok) {
        ++stats_.klt_lost;
        continue;
      }
      TrackedFeature f = features_[i];
      const Eigen::Vector2d ip = idealPixel(f.m), ic = idealPixel(m);
      f.px = uv;
      f.m = m;
      f.age += 1;
      f.has_stereo = false;
      kept.push_back(f);
      ideal_prev.emplace_back(ip.x(), ip.y());
      ideal_cur.emplace_back(ic.x(), ic.y());
    }
    // RANSAC on the fundamental matrix of the ideal pinhole coordinates (8-point minimal sets).
    if (kept.size() >= 12) {
      std::vector<uchar> inlier;
      cv::findFundamentalMat(ideal_prev, ideal_cur, cv::FM_RANSAC, p_.ransac_threshold_px,
                             p_.ransac_confidence, inlier);
      if (inlier.size() == kept.size()) {
        std::vector<TrackedFeature> in;
        for (size_t i = 0; i < kept.size(); ++i) {
          if (inlier[i])
            in.push_back(kept[i]);
          else
            ++stats_.ransac_outliers;
        }
        kept.swap(in);
      }
    }
    features_.swap(kept);
  } else {
    features_.clear();
  }
  stats_.tracked = static_cast<int>(features_.size());
  detect(gray);
  prev_pyramid_.swap(pyramid);
  return features_;
}

cv::Mat shiTomasiResponse(const cv::Mat& gray) {
  CornerWorkspace ws;
  cv::Mat eig;
  shiTomasiResponse(gray, &eig, &ws);
  return eig;
}

void shiTomasiResponse(const cv::Mat& gray, cv::Mat* eig, CornerWorkspace* ws) {
  // Gradients in intensity fraction per pixel (Sobel 3x3 has gain 8 on a unit ramp).
  const double s = 1.0 / (8.0 * 255.0);
  cv::Sobel(gray, ws->dx, CV_32F, 1, 0, 3, s);
  cv::Sobel(gray, ws->dy, CV_32F, 0, 1, 3, s);
  ws->xx.create(gray.size(), CV_32F);
  ws->xy.create(gray.size(), CV_32F);
  ws->yy.create(gray.size(), CV_32F);
  for (int y = 0; y < gray.rows; ++y) {
    const float* gx = ws->dx.ptr<float>(y);
    const float* gy = ws->dy.ptr<float>(y);
    float* a = ws->xx.ptr<float>(y);
    float* b = ws->xy.ptr<float>(y);
    float* c = ws->yy.ptr<float>(y);
    for (int x = 0; x < gray.cols; ++x) {
      a[x] = gx[x] * gx[x];
      b[x] = gx[x] * gy[x];
      c[x] = gy[x] * gy[x];
    }
  }
  // 3x3 mean of the structure tensor (in place: OpenCV's box filter handles aliasing).
  const cv::Size block(3, 3);
  cv::boxFilter(ws->xx, ws->xx, -1, block);
  cv::boxFilter(ws->xy, ws->xy, -1, block);
  cv::boxFilter(ws->yy, ws->yy, -1, block);
  eig->create(gray.size(), CV_32F);
  for (int y = 0; y < gray.rows; ++y) {
    const float* a = ws->xx.ptr<float>(y);
    const float* b = ws->xy.ptr<float>(y);
    const float* c = ws->yy.ptr<float>(y);
    float* e = eig->ptr<float>(y);
    for (int x = 0; x < gray.cols; ++x) {
      const float h = 0.5f * (a[x] - c[x]);
      e[x] = 0.5f * (a[x] + c[x]) - std::sqrt(h * h + b[x] * b[x]);
    }
  }
}

void FeatureTracker::detect(const cv::Mat& gray) {
  const int need = p_.max_features - static_cast<int>(features_.size());
  if (need <= 0) return;
  // Occupancy mask: no new corner within min_distance of a tracked one.
  mask_.create(gray.size(), CV_8UC1);
  mask_.setTo(cv::Scalar(255));
  cv::Mat& mask = mask_;
  for (const auto& f : features_)
    cv::circle(mask, cv::Point(static_cast<int>(f.px.x()), static_cast<int>(f.px.y())),
               p_.min_distance_px, cv::Scalar(0), cv::FILLED);
  shiTomasiResponse(gray, &eig_, &corner_ws_);
  const cv::Mat& eig = eig_;
  double max_eig = 0;
  cv::minMaxLoc(eig, nullptr, &max_eig);
  const float thr =
      static_cast<float>(std::max(p_.min_corner_response, p_.quality_level * max_eig));
  cv::dilate(eig, dil_, cv::Mat());  // 3x3 non-maximum suppression
  const cv::Mat& dil = dil_;

  const int cells = p_.grid_cols * p_.grid_rows;
  const int quota = std::max(1, (p_.max_features + cells - 1) / cells);
  std::vector<int> in_cell(cells, 0);
  const double cw = static_cast<double>(gray.cols) / p_.grid_cols;
  const double ch = static_cast<double>(gray.rows) / p_.grid_rows;
  auto cellOf = [&](double x, double y) {
    const int c = std::min(p_.grid_cols - 1, static_cast<int>(x / cw));
    const int r = std::min(p_.grid_rows - 1, static_cast<int>(y / ch));
    return r * p_.grid_cols + c;
  };
  for (const auto& f : features_) ++in_cell[cellOf(f.px.x(), f.px.y())];

  struct Cand {
    float v;
    int x, y;
  };
  std::vector<std::vector<Cand>> per_cell(cells);
  const int b = std::max(p_.border_px, 1);
  for (int y = b; y < gray.rows - b; ++y) {
    const float* e = eig.ptr<float>(y);
    const float* d = dil.ptr<float>(y);
    const uchar* mk = mask.ptr<uchar>(y);
    for (int x = b; x < gray.cols - b; ++x)
      if (e[x] >= thr && e[x] == d[x] && mk[x]) per_cell[cellOf(x, y)].push_back({e[x], x, y});
  }
  int added = 0;
  for (int c = 0; c < cells && added < need; ++c) {
    auto& cand = per_cell[c];
    std::sort(cand.begin(), cand.end(), [](const Cand& a, const Cand& b) { return a.v > b.v; });
    for (const auto& k : cand) {
      if (in_cell[c] >= quota || added >= need) break;
      if (!mask.at<uchar>(k.y, k.x)) continue;  // suppressed by a corner accepted just now
      TrackedFeature f;
      f.px = Eigen::Vector2d(k.x, k.y);
      if (!cam0_.undistortPixel(f.px, &f.m)) continue;
      f.id = next_id_++;
      f.age = 1;
      features_.push_back(f);
      cv::circle(mask, cv::Point(k.x, k.y), p_.min_distance_px, cv::Scalar(0), cv::FILLED);
      ++in_cell[c];
      ++added;
    }
  }
  stats_.detected = added;
}

double triangulateStereo(const Eigen::Vector2d& m0, const Eigen::Vector2d& m1,
                         const Eigen::Isometry3d& T_C0_C1) {
  // Solve z0 * b0 = R_C0_C1 * (z1 * b1) + t_C0_C1 for (z0, z1) in least squares.
  const Eigen::Vector3d b0(m0.x(), m0.y(), 1.0), b1(m1.x(), m1.y(), 1.0);
  Eigen::Matrix<double, 3, 2> A;
  A.col(0) = b0;
  A.col(1) = -(T_C0_C1.linear() * b1);
  const Eigen::Vector2d z = (A.transpose() * A).ldlt().solve(A.transpose() * T_C0_C1.translation());
  if (!(z(0) > 0) || !(z(1) > 0)) return -1.0;
  return z(0);
}

void FeatureTracker::matchStereo(const cv::Mat& gray_right, const CameraModel& cam1,
                                 const Eigen::Isometry3d& T_C0_C1) {
  stats_.stereo_matched = 0;
  if (features_.empty()) return;
  if (gray_right.type() != CV_8UC1 || gray_right.cols != cam1.width() ||
      gray_right.rows != cam1.height())
    throw std::invalid_argument("FeatureTracker::matchStereo: right image does not match camera 1");
  if (prev_pyramid_.empty()) return;
  const cv::Size win(p_.klt_window_px, p_.klt_window_px);
  std::vector<cv::Mat>& right = right_pyramid_;
  cv::buildOpticalFlowPyramid(gray_right, right, win, p_.stereo_pyramid_levels);
  std::vector<cv::Point2f> left_pts, right_pts, back;
  // Initial guess: the corner's ray at a typical depth mapped into view 1, which absorbs the
  // pair's rotation and principal-point offset (the views are not rectified).
  const Eigen::Isometry3d T_C1_C0 = T_C0_C1.inverse();
  for (const auto& f : features_) {
    left_pts.emplace_back(f.px.x(), f.px.y());
    Eigen::Vector2d guess;
    const Eigen::Vector3d p_C1 =
        T_C1_C0 * (p_.stereo_init_depth * Eigen::Vector3d(f.m.x(), f.m.y(), 1.0));
    if (!cam1.project(p_C1, &guess)) guess = f.px;
    right_pts.emplace_back(guess.x(), guess.y());
  }
  std::vector<uchar> st, st_back;
  std::vector<float> err;
  const cv::TermCriteria crit(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  // prev_pyramid_ holds the current left image after track().
  cv::calcOpticalFlowPyrLK(prev_pyramid_, right, left_pts, right_pts, st, err, win,
                           p_.stereo_pyramid_levels, crit, cv::OPTFLOW_USE_INITIAL_FLOW);
  back = left_pts;
  cv::calcOpticalFlowPyrLK(right, prev_pyramid_, right_pts, back, st_back, err, win,
                           p_.stereo_pyramid_levels, crit, cv::OPTFLOW_USE_INITIAL_FLOW);
  // Essential matrix of the calibrated pair: m0^T E m1 = 0 with E = [t]x R (T_C0_C1).
  const Eigen::Matrix3d R = T_C0_C1.linear();
  const Eigen::Vector3d t = T_C0_C1.translation();
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d E = tx * R;
  for (size_t i = 0; i < features_.size(); ++i) {
    auto& f = features_[i];
    f.has_stereo = false;
    const Eigen::Vector2d uv(right_pts[i].x, right_pts[i].y);
    Eigen::Vector2d m1;
    if (!st[i] || !st_back[i] || cv::norm(back[i] - left_pts[i]) > p_.forward_backward_px ||
        !cam1.inImage(uv, p_.border_px) || !cam1.undistortPixel(uv, &m1))
      continue;
    // Distance of m0 from the epipolar line of m1, in pixels of view 0.
    const Eigen::Vector3d line = E * Eigen::Vector3d(m1.x(), m1.y(), 1.0);
    const double dist = std::abs(line.dot(Eigen::Vector3d(f.m.x(), f.m.y(), 1.0))) /
                        std::max(1e-12, line.head<2>().norm());
    if (dist * cam0_.focal() > p_.stereo_max_epipolar) continue;
    const double z = triangulateStereo(f.m, m1, T_C0_C1);
    if (!(z >= p_.stereo_min_depth && z <= p_.stereo_max_depth)) continue;
    f.has_stereo = true;
    f.m_right = m1;
    f.stereo_depth = z;
    ++stats_.stereo_matched;
  }
}

void FeatureTracker::removeFeatures(const std::vector<uint64_t>& ids) {
  if (ids.empty()) return;
  features_.erase(std::remove_if(features_.begin(), features_.end(),
                                 [&](const TrackedFeature& f) {
                                   return std::find(ids.begin(), ids.end(), f.id) != ids.end();
                                 }),
                  features_.end());
}

}  // namespace superodom::visual
