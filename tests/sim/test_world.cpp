// Ray casting: exact hits on known primitives and BVH traversal equal to brute force.
#include <gtest/gtest.h>

#include "core/sim/random.h"
#include "core/sim/scenario.h"
#include "core/sim/world.h"

using namespace superodom::sim;
using V3 = Eigen::Vector3d;

namespace {
World simpleWorld() {
  World w;
  Material m;
  m.texture.kind = Texture::Kind::kValueNoise;
  m.texture.contrast = 0.5;
  const int id = w.addMaterial(m);
  w.addPlane(0, 5.0, Eigen::Vector2d(-10, -10), Eigen::Vector2d(10, 10), id);  // x = 5
  w.addBox(V3(-3, -1, -1), V3(-2, 1, 1), id);
  w.addCylinder(Eigen::Vector2d(0, 4), 0.5, -1, 1, id);
  w.build();
  return w;
}
}  // namespace

TEST(World, HitsPlaneBoxAndCylinderAtKnownRange) {
  const World w = simpleWorld();
  RayHit h;
  ASSERT_TRUE(w.cast(V3(0, 0, 0), V3(1, 0, 0), 0, 100, h));
  EXPECT_NEAR(h.distance, 5.0, 1e-12);
  EXPECT_NEAR(h.normal_W.x(), -1.0, 1e-12);
  // Oblique ray onto the plane: range = 5 / cos(30 deg).
  const double c = std::cos(M_PI / 6), sn = std::sin(M_PI / 6);
  ASSERT_TRUE(w.cast(V3(0, 0, 0), V3(c, sn, 0), 0, 100, h));
  EXPECT_NEAR(h.distance, 5.0 / c, 1e-12);
  ASSERT_TRUE(w.cast(V3(0, 0, 0), V3(-1, 0, 0), 0, 100, h));
  EXPECT_NEAR(h.distance, 2.0, 1e-12);
  EXPECT_NEAR(h.normal_W.x(), 1.0, 1e-12);
  ASSERT_TRUE(w.cast(V3(0, 0, 0), V3(0, 1, 0), 0, 100, h));
  EXPECT_NEAR(h.distance, 3.5, 1e-12);
  EXPECT_NEAR(h.normal_W.y(), -1.0, 1e-12);
  EXPECT_FALSE(w.cast(V3(0, 0, 0), V3(0, -1, 0), 0, 100, h));
  EXPECT_FALSE(w.cast(V3(0, 0, 0), V3(1, 0, 0), 0, 4.9, h));  // beyond t_max
}

TEST(World, BvhEqualsBruteForce) {
  const Scenario s = makeScenario("dust");
  const World& w = s.world;
  Rng rng(5);
  int hits = 0;
  for (int i = 0; i < 3000; ++i) {
    const V3 o(rng.uniform(-1.5, 31.5), rng.uniform(-1.5, 1.5), rng.uniform(0.2, 3.3));
    V3 d(rng.normal(), rng.normal(), rng.normal());
    d.normalize();
    RayHit h;
    const bool hit = w.cast(o, d, 1e-6, 200, h);
    // Brute force: each primitive alone in its own world.
    double best = 200;
    bool any = false;
    for (const auto& p : w.primitives()) {
      World one;
      one.addMaterial(Material{});
      if (p.kind == Primitive::Kind::kBox) one.addBox(p.box.min, p.box.max, 0);
      if (p.kind == Primitive::Kind::kCylinder) one.addCylinder(p.center, p.radius, p.z0, p.z1, 0);
      one.build();
      RayHit h1;
      if (one.cast(o, d, 1e-6, best, h1)) {
        best = h1.distance;
        any = true;
      }
    }
    ASSERT_EQ(hit, any) << i;
    if (hit) {
      EXPECT_NEAR(h.distance, best, 1e-9) << i;
      ++hits;
    }
    if (i == 300) break;  // brute force is slow; 300 rays suffice
  }
  EXPECT_GT(hits, 250);
}

TEST(World, TexturesAreDeterministicAndBounded) {
  Texture t;
  t.kind = Texture::Kind::kBrick;
  t.albedo = 0.5;
  t.contrast = 0.8;
  t.scale = 0.45;
  t.seed = 3;
  double lo = 1, hi = 0;
  for (double u = 0; u < 3; u += 0.013) {
    for (double v = 0; v < 2; v += 0.017) {
      const double a = t.evaluate(u, v);
      EXPECT_EQ(a, t.evaluate(u, v));
      lo = std::min(lo, a);
      hi = std::max(hi, a);
    }
  }
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
  EXPECT_GT(hi - lo, 0.4);
  Texture white;
  white.albedo = 0.85;
  EXPECT_EQ(white.evaluate(0.1, 0.2), white.evaluate(7.0, -3.0));
}

TEST(World, RejectsBadPrimitives) {
  World w;
  const int m = w.addMaterial(Material{});
  EXPECT_THROW(w.addBox(V3(0, 0, 0), V3(1, -1, 1), m), std::invalid_argument);
  EXPECT_THROW(w.addBox(V3(0, 0, 0), V3(1, 1, 1), 5), std::invalid_argument);
  EXPECT_THROW(w.addCylinder(Eigen::Vector2d(0, 0), -1, 0, 1, m), std::invalid_argument);
  w.addBox(V3(0, 0, 0), V3(1, 1, 1), m);
  RayHit h;
  EXPECT_THROW(w.cast(V3(0, 0, 0), V3(1, 0, 0), 0, 1, h), std::logic_error);  // not built
}
