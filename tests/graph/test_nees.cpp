// Covariance honesty: Monte-Carlo of simulated runs with fixed seeds; the average NEES of the
// newest keyframe pose (6 dof) must lie inside the two-sided 95% chi-square bounds.
#include <gtest/gtest.h>

#include "tests/graph/window_sim.h"

namespace superodom {
namespace {

// Wilson-Hilferty approximation of the chi-square quantile with k dof at the standard-normal
// quantile z.
double chi2Quantile(double k, double z) {
  const double a = 2.0 / (9.0 * k);
  return k * std::pow(1.0 - a + z * std::sqrt(a), 3.0);
}

TEST(CovarianceHonesty, AverageNeesOfKeyframePosesWithinChi2Bounds) {
  const int runs = 25, nodes = 25;
  double nees_sum = 0.0;
  int count = 0;
  for (int r = 0; r < runs; ++r) {
    const auto s = test::makeScenario(nodes, 7000 + r);
    WindowOptions wo;
    SlidingWindowGraph g(wo);
    test::runScenario(s, g, true, [&](SlidingWindowGraph& g, size_t k, const auto&) {
      if (k != s.node_t.size() - 1) return;  // one sample per run: the final newest node
      const NavState x = g.newest();
      const NavState& t = s.truth[k];
      Eigen::Matrix<double, 6, 1> e;
      e << x.p_W - t.p_W, so3::Log(Eigen::Quaterniond(t.q_WB.inverse() * x.q_WB));
      const Eigen::Matrix<double, 6, 6> P = g.covariance(g.size() - 1).topLeftCorner<6, 6>();
      nees_sum += e.dot(P.ldlt().solve(e));
      ++count;
    });
  }
  const double dof = 6.0 * count;
  const double lo = chi2Quantile(dof, -1.959964) / count, hi = chi2Quantile(dof, 1.959964) / count;
  const double avg = nees_sum / count;
  std::cout << "average pose NEES " << avg << " over " << count << " runs, 95% bounds [" << lo
            << ", " << hi << "]\n";
  EXPECT_GT(avg, lo);
  EXPECT_LT(avg, hi);
}

}  // namespace
}  // namespace superodom
