// BackEndParams::along_track_correlation: the emitted relative-pose covariance gets its
// translational variance along the factor's translation multiplied by (1 + rho) / (1 - rho);
// the orthogonal directions, the rotation and the cross terms keep theirs, the result stays
// SPD, tiny translations and rho = 0 leave the covariance bit-identical, and the params parse
// strictly (range [0, 0.95], min translation >= 0). The conditional form divides the
// information along u by the factor and keeps it on the C^-1-orthogonal directions.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <superodom/json_params.hpp>

#include "visual_odometry.h"

namespace superodom::visual {
namespace {

using M6 = Eigen::Matrix<double, 6, 6>;

// A dense SPD covariance over [dp, dtheta] with correlated translation and rotation.
M6 denseCovariance() {
  Eigen::Matrix<double, 6, 6> A;
  A << 0.02, 0.003, -0.001, 0.0005, 0.0, 0.001,  //
      0.0, 0.015, 0.002, 0.0, 0.0007, 0.0,       //
      0.0, 0.0, 0.01, 0.0002, 0.0, -0.0004,      //
      0.0, 0.0, 0.0, 0.004, 0.0003, 0.0,         //
      0.0, 0.0, 0.0, 0.0, 0.003, 0.0001,         //
      0.0, 0.0, 0.0, 0.0, 0.0, 0.002;
  return A.transpose() * A;
}

// Two unit vectors orthogonal to u.
void orthoBasis(const Eigen::Vector3d& u, Eigen::Vector3d* v, Eigen::Vector3d* w) {
  *v = u.unitOrthogonal();
  *w = u.cross(*v);
}

TEST(AlongTrack, InflatesVarianceAlongTheTranslationOnly) {
  const M6 C = denseCovariance();
  const Eigen::Vector3d t(0.31, -0.12, 0.05);
  const Eigen::Vector3d u = t.normalized();
  Eigen::Vector3d v, w;
  orthoBasis(u, &v, &w);
  for (double rho : {0.25, 0.5, 0.95}) {
    const double f = (1 + rho) / (1 - rho);
    const M6 D = inflateAlongTrack(C, t, rho, 0.01);
    const Eigen::Matrix3d S = C.topLeftCorner<3, 3>(), T = D.topLeftCorner<3, 3>();
    EXPECT_NEAR(u.dot(T * u), f * u.dot(S * u), 1e-15 * f) << rho;
    // Orthogonal variances and covariances, including the u-v cross terms, unchanged.
    EXPECT_NEAR(v.dot(T * v), v.dot(S * v), 1e-17);
    EXPECT_NEAR(w.dot(T * w), w.dot(S * w), 1e-17);
    EXPECT_NEAR(v.dot(T * w), v.dot(S * w), 1e-17);
    EXPECT_NEAR(u.dot(T * v), u.dot(S * v), 1e-17);
    // Rotation block and translation-rotation cross terms bit-identical.
    EXPECT_TRUE((D.bottomRows<3>().array() == C.bottomRows<3>().array()).all());
    EXPECT_TRUE((D.topRightCorner<3, 3>().array() == C.topRightCorner<3, 3>().array()).all());
    // Symmetric positive definite.
    EXPECT_LE((D - D.transpose()).cwiseAbs().maxCoeff(), 1e-18);
    Eigen::LLT<M6> llt(D);
    EXPECT_EQ(llt.info(), Eigen::Success);
    // The update is PSD: D - C has one non-zero eigenvalue, (f - 1) u^T S u, along u.
    Eigen::SelfAdjointEigenSolver<M6> es(D - C);
    EXPECT_GE(es.eigenvalues().minCoeff(), -1e-17);
    EXPECT_NEAR(es.eigenvalues().maxCoeff(), (f - 1) * u.dot(S * u), 1e-15 * f);
  }
}

TEST(AlongTrack, ScaleDoesNotMatterOnlyDirection) {
  const M6 C = denseCovariance();
  const Eigen::Vector3d t(0.0, 0.4, -0.3);
  const M6 a = inflateAlongTrack(C, t, 0.5, 0.01), b = inflateAlongTrack(C, -7.0 * t, 0.5, 0.01);
  EXPECT_LE((a - b).cwiseAbs().maxCoeff(), 1e-17);
  // rho = 0.5: x3 along u.
  const Eigen::Vector3d u = t.normalized();
  EXPECT_NEAR(u.dot(a.topLeftCorner<3, 3>() * u), 3 * u.dot(C.topLeftCorner<3, 3>() * u), 1e-16);
}

TEST(AlongTrack, LeavesTinyTranslationsAndRhoZeroUntouched) {
  const M6 C = denseCovariance();
  EXPECT_EQ(inflateAlongTrack(C, Eigen::Vector3d(0.3, 0, 0), 0.0, 0.01), C);
  EXPECT_EQ(inflateAlongTrack(C, Eigen::Vector3d(0.004, 0.005, 0), 0.5, 0.01), C);  // 6.4 mm
  EXPECT_EQ(inflateAlongTrack(C, Eigen::Vector3d::Zero(), 0.5, 0.0), C);
  EXPECT_NE(inflateAlongTrack(C, Eigen::Vector3d(0.006, 0.008, 0), 0.5, 0.01), C);  // 10 mm
}

TEST(AlongTrack, ConditionalFormDividesTheInformationAlongU) {
  // A covariance whose translation along u is strongly correlated with the rotation: marginal
  // variance large, conditional variance small (as in the corridor).
  M6 C = denseCovariance();
  const Eigen::Vector3d t(0.2, 0.1, 0.0);
  const Eigen::Vector3d u = t.normalized();
  Eigen::Matrix<double, 6, 1> u6 = Eigen::Matrix<double, 6, 1>::Zero();
  u6.head<3>() = u;
  Eigen::Matrix<double, 6, 1> g;
  g << 10 * u, 0.0, 0.0, 1.0;
  C += 0.05 * g * g.transpose();
  const M6 L = C.inverse();
  const double f = 3;  // rho = 0.5
  const M6 D = inflateAlongTrack(C, t, 0.5, 0.01, true);
  const M6 L2 = D.inverse();
  EXPECT_NEAR(u6.dot(L2 * u6), u6.dot(L * u6) / f, 1e-9 * u6.dot(L * u6));
  // Directions C^-1-orthogonal to u6 keep their information.
  const Eigen::Matrix<double, 6, 1> a = L * u6;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix<double, 6, 1> v = Eigen::Matrix<double, 6, 1>::Unit(k);
    v -= (v.dot(a) / u6.dot(a)) * u6;  // v^T L u6 = 0
    EXPECT_NEAR(v.dot(L2 * v), v.dot(L * v), 1e-9 * v.dot(L * v)) << k;
  }
  EXPECT_EQ(Eigen::LLT<M6>(D).info(), Eigen::Success);
  EXPECT_TRUE((D.bottomRows<3>().array() == C.bottomRows<3>().array()).all());
  // The marginal form, by contrast, removes far more than the along-u information here.
  const M6 Dm = inflateAlongTrack(C, t, 0.5, 0.01, false);
  EXPECT_LT(u6.dot(Dm.inverse() * u6), u6.dot(L2 * u6) / 10);
}

std::string paramsWith(const std::string& back_end) {
  return "{\"camera\":{\"resolution\":[640,480],\"intrinsics\":[400,400,320,240]},"
         "\"back_end\":{" +
         back_end + "}}";
}

std::string parseError(const std::string& back_end) {
  try {
    parseVisualParams(paramsWith(back_end));
  } catch (const json_params::ParamError& e) {
    return e.what();
  }
  return "";
}

TEST(AlongTrack, ParamsParseStrictly) {
  const auto p = parseVisualParams(paramsWith(""));
  EXPECT_EQ(p.back_end.along_track_correlation, 0.0);
  EXPECT_EQ(p.back_end.along_track_min_translation, 0.01);
  const auto q = parseVisualParams(
      paramsWith("\"along_track_correlation\": 0.5, \"along_track_min_translation_m\": 0.02"));
  EXPECT_EQ(q.back_end.along_track_correlation, 0.5);
  EXPECT_EQ(q.back_end.along_track_min_translation, 0.02);
  EXPECT_FALSE(q.back_end.along_track_conditional);
  EXPECT_TRUE(parseVisualParams(paramsWith("\"along_track_conditional\": true"))
                  .back_end.along_track_conditional);
  EXPECT_NE(parseError("\"along_track_conditional\": 1").find("/back_end/along_track_conditional"),
            std::string::npos);
  EXPECT_EQ(parseVisualParams(paramsWith("\"along_track_correlation\": 0.95"))
                .back_end.along_track_correlation,
            0.95);
  for (const char* bad : {"\"along_track_correlation\": 0.96", "\"along_track_correlation\": -0.1",
                          "\"along_track_correlation\": 1", "\"along_track_correlation\": \"x\""}) {
    const std::string e = parseError(bad);
    EXPECT_NE(e.find("/back_end/along_track_correlation"), std::string::npos) << bad << ": " << e;
  }
  const std::string e = parseError("\"along_track_min_translation_m\": -1");
  EXPECT_NE(e.find("/back_end/along_track_min_translation_m"), std::string::npos) << e;
  const std::string typo = parseError("\"along_track_corelation\": 0.5");
  EXPECT_NE(typo.find("/back_end/along_track_corelation: unknown key"), std::string::npos) << typo;
}

}  // namespace
}  // namespace superodom::visual
