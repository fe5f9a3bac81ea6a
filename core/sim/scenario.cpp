#include "core/sim/scenario.h"

#include <cmath>
#include <stdexcept>

#include "core/sim/random.h"

namespace superodom::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
using V3 = Eigen::Vector3d;
using V2 = Eigen::Vector2d;

// Body (IMU) height above the floor for a hand-carried rig [m].
constexpr double kCarryHeight = 1.3;

Material mat(const std::string& name, Texture::Kind kind, double albedo, double contrast,
             double scale, uint64_t seed, double reflectivity) {
  Material m;
  m.name = name;
  m.texture.kind = kind;
  m.texture.albedo = albedo;
  m.texture.contrast = contrast;
  m.texture.scale = scale;
  m.texture.seed = seed;
  m.lidar_reflectivity = reflectivity;
  return m;
}

// The hand-held rig (sensor frames relative to B = IMU) shared by all scenarios.
SensorRig defaultRig() {
  SensorRig r;
  // LiDAR on top of the IMU, slightly rotated (mounting tolerance).
  r.lidar.T_B_L = makeExtrinsic(V3(0.05, 0.0, 0.15), 0.5, -0.8, 1.2);
  // Camera looking forward along x_B: optical z_C = x_B, x_C = -y_B, y_C = -z_B.
  Eigen::Matrix3d R_base;
  R_base << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  r.camera.T_B_C = makeExtrinsic(V3(0.12, -0.03, 0.05), 0.8, 2.0, -0.6, R_base);
  r.camera.time_offset_s = 0.005;  // camera stamps 5 ms early
  r.wheel.T_B_O = makeExtrinsic(V3(-0.10, 0.0, -0.30), 0.0, 0.0, 0.0);
  r.wheel.time_offset_s = 0.010;
  r.gnss.T_B_G = makeExtrinsic(V3(-0.05, 0.0, 0.25), 0.0, 0.0, 0.0);
  return r;
}

RouteLeg moveLeg(V3 p) {
  return [p](RouteBuilder& b, double v) { b.moveTo(p, v); };
}
RouteLeg strafeLeg(V3 p, double yaw) {
  return [p, yaw](RouteBuilder& b, double v) { b.moveToFacing(p, v, yaw); };
}
RouteLeg turnLeg(double dyaw, double rate) {
  return [dyaw, rate](RouteBuilder& b, double) { b.turnBy(dyaw, rate); };
}

// A hollow box room/corridor: floor, ceiling and four walls of thickness th around the interior.
void addShell(World& w, const V3& lo, const V3& hi, double th, int floor, int wall, int ceiling,
              bool walls_x = true, bool walls_y = true) {
  w.addBox(V3(lo.x() - th, lo.y() - th, lo.z() - th), V3(hi.x() + th, hi.y() + th, lo.z()), floor);
  w.addBox(V3(lo.x() - th, lo.y() - th, hi.z()), V3(hi.x() + th, hi.y() + th, hi.z() + th),
           ceiling);
  if (walls_y) {
    w.addBox(V3(lo.x() - th, lo.y() - th, lo.z()), V3(hi.x() + th, lo.y(), hi.z()), wall);
    w.addBox(V3(lo.x() - th, hi.y(), lo.z()), V3(hi.x() + th, hi.y() + th, hi.z()), wall);
  }
  if (walls_x) {
    w.addBox(V3(lo.x() - th, lo.y(), lo.z()), V3(lo.x(), hi.y(), hi.z()), wall);
    w.addBox(V3(hi.x(), lo.y(), lo.z()), V3(hi.x() + th, hi.y(), hi.z()), wall);
  }
}

Scenario corridor() {
  Scenario s;
  s.name = "corridor";
  s.description =
      "Long-Corridor: hand-carried walk along a 300 m long, 2.4 m wide, 3 m high corridor with "
      "flat walls and no end in LiDAR range (100 m): geometry constrains nothing along x "
      "(LiDAR-degenerate axis). Walls carry visual texture.";
  World& w = s.world;
  const int wall =
      w.addMaterial(mat("painted_wall", Texture::Kind::kValueNoise, 0.55, 0.45, 0.35, 11, 0.55));
  const int floor =
      w.addMaterial(mat("floor_tiles", Texture::Kind::kChecker, 0.45, 0.35, 0.6, 12, 0.35));
  const int ceiling =
      w.addMaterial(mat("ceiling", Texture::Kind::kValueNoise, 0.75, 0.2, 0.8, 13, 0.7));
  addShell(w, V3(-150, -1.2, 0), V3(150, 1.2, 3.0), 0.2, floor, wall, ceiling,
           /*walls_x=*/false);
  w.build();
  s.env.ambient_light = 1.0;
  s.rig = defaultRig();
  s.start_p_W = V3(-36, 0.0, kCarryHeight);
  s.start_yaw = 0.0;
  const double rate = kPi;  // 180 deg/s turn-arounds at the ends
  s.lap = {moveLeg(V3(-12, 0.25, kCarryHeight)), moveLeg(V3(12, -0.2, kCarryHeight)),
           moveLeg(V3(38, 0.1, kCarryHeight)),   turnLeg(kPi, rate),
           moveLeg(V3(12, 0.2, kCarryHeight)),   moveLeg(V3(-12, -0.25, kCarryHeight)),
           moveLeg(V3(-38, 0.0, kCarryHeight)),  turnLeg(-kPi, rate)};
  return s;
}

Scenario courtyard() {
  Scenario s;
  s.name = "courtyard";
  s.description =
      "Benign outdoor courtyard: brick buildings on four sides, a colonnade of pillars, trees and "
      "a fountain; richly textured, well lit, open sky (GNSS available with outages).";
  World& w = s.world;
  const int ground = w.addMaterial(mat("paving", Texture::Kind::kChecker, 0.45, 0.4, 0.8, 21, 0.3));
  const int brick = w.addMaterial(mat("brick", Texture::Kind::kBrick, 0.5, 0.8, 0.45, 22, 0.45));
  const int stone = w.addMaterial(mat("stone", Texture::Kind::kValueNoise, 0.6, 0.5, 0.3, 23, 0.6));
  const int bark = w.addMaterial(mat("bark", Texture::Kind::kValueNoise, 0.3, 0.4, 0.08, 24, 0.3));
  const int foliage =
      w.addMaterial(mat("foliage", Texture::Kind::kValueNoise, 0.35, 0.6, 0.15, 25, 0.2));
  w.addBox(V3(-70, -70, -0.3), V3(70, 70, 0.0), ground);
  w.addBox(V3(-30, 22, 0), V3(30, 34, 12), brick);    // north
  w.addBox(V3(-30, -34, 0), V3(30, -22, 10), brick);  // south
  w.addBox(V3(-36, -22, 0), V3(-26, 22, 9), brick);   // west
  w.addBox(V3(24, -22, 0), V3(34, -4, 15), brick);    // east, two blocks with a passage
  w.addBox(V3(24, 4, 0), V3(34, 22, 15), brick);
  w.addBox(V3(-22, 16.5, 4.0), V3(22, 22, 4.4), stone);  // colonnade roof
  for (int i = 0; i <= 11; ++i) w.addCylinder(V2(-22 + 4 * i, 17.0), 0.3, 0.0, 4.0, stone);
  w.addCylinder(V2(0, 0), 2.5, 0.0, 0.8, stone);  // fountain basin
  w.addCylinder(V2(0, 0), 0.4, 0.8, 2.2, stone);
  const V2 trees[] = {{-8, 6}, {8, 6}, {-8, -6}, {8, -6}, {-20, -17}, {18, -17}, {-20, 8}};
  for (const auto& t : trees) {
    w.addCylinder(t, 0.2, 0.0, 2.8, bark);
    w.addBox(V3(t.x() - 1.4, t.y() - 1.4, 2.8), V3(t.x() + 1.4, t.y() + 1.4, 5.0), foliage);
  }
  const V3 benches[] = {{-4, -9, 0}, {4, 9, 0}, {-21, 0, 0}, {20, 2, 0}};
  for (const auto& b : benches) w.addBox(b + V3(-1, -0.25, 0), b + V3(1, 0.25, 0.45), stone);
  w.build();
  s.env.ambient_light = 1.0;
  s.env.sky_radiance = 1.1;
  s.rig = defaultRig();
  s.rig.has_gnss = true;
  s.start_p_W = V3(-15, -12, kCarryHeight);
  s.start_yaw = 0.0;
  s.lap = {moveLeg(V3(15, -12, kCarryHeight)), moveLeg(V3(15, 12, kCarryHeight)),
           moveLeg(V3(-15, 12, kCarryHeight)), moveLeg(V3(-15, -12, kCarryHeight))};
  return s;
}

Scenario darkRoom() {
  Scenario s;
  s.name = "dark_room";
  s.description =
      "Dark-Room: a 12 x 7.8 m room lit at 1.2% of normal, with furniture, off a lit hallway; the "
      "walk starts inside the dark room, leaves through the door with fast turns in the hallway "
      "and comes back: images are near-black inside.";
  World& w = s.world;
  const int wall = w.addMaterial(mat("wall", Texture::Kind::kValueNoise, 0.6, 0.45, 0.4, 31, 0.6));
  const int floor =
      w.addMaterial(mat("carpet", Texture::Kind::kValueNoise, 0.4, 0.4, 0.2, 32, 0.3));
  const int ceiling =
      w.addMaterial(mat("ceiling", Texture::Kind::kValueNoise, 0.8, 0.15, 1.0, 33, 0.7));
  const int wood = w.addMaterial(mat("wood", Texture::Kind::kBrick, 0.45, 0.5, 0.9, 34, 0.4));
  // Hallway x in [-15, 15], y in [-1.5, 1.5]; room x in [-6, 6], y in [1.7, 9.5]; door at x in
  // [-1, 1] through the wall y in [1.5, 1.7].
  w.addBox(V3(-15.2, -1.7, -0.2), V3(15.2, 9.7, 0.0), floor);
  w.addBox(V3(-15.2, -1.7, 3.0), V3(15.2, 9.7, 3.2), ceiling);
  w.addBox(V3(-15.2, -1.7, 0), V3(15.2, -1.5, 3), wall);  // hallway south
  w.addBox(V3(-15.2, -1.5, 0), V3(-15.0, 1.5, 3), wall);  // hallway ends
  w.addBox(V3(15.0, -1.5, 0), V3(15.2, 1.5, 3), wall);
  w.addBox(V3(-15.2, 1.5, 0), V3(-1.0, 1.7, 3), wall);  // dividing wall with door
  w.addBox(V3(1.0, 1.5, 0), V3(15.2, 1.7, 3), wall);
  w.addBox(V3(-1.0, 1.5, 2.2), V3(1.0, 1.7, 3), wall);
  w.addBox(V3(-6.2, 1.7, 0), V3(-6.0, 9.5, 3), wall);  // room
  w.addBox(V3(6.0, 1.7, 0), V3(6.2, 9.5, 3), wall);
  w.addBox(V3(-6.2, 9.5, 0), V3(6.2, 9.7, 3), wall);
  w.addBox(V3(-5.0, 8.6, 0), V3(-1.5, 9.5, 2.0), wood);  // shelves, tables, a column
  w.addBox(V3(1.5, 8.9, 0), V3(5.5, 9.5, 1.2), wood);
  w.addBox(V3(-5.5, 3.0, 0), V3(-4.7, 6.0, 0.75), wood);
  w.addBox(V3(4.8, 2.5, 0), V3(5.8, 5.0, 1.8), wood);
  w.addCylinder(V2(0.0, 5.5 + 1.6), 0.25, 0.0, 3.0, wall);
  w.build();
  s.env.ambient_light = 0.9;
  LightZone room;
  room.region.min = V3(-6.0, 1.6, -1.0);
  room.region.max = V3(6.0, 9.5, 4.0);
  room.level = 0.012;
  s.env.zones.push_back(room);
  s.rig = defaultRig();
  s.rig.camera.exposure_gain = 1.5;
  s.start_p_W = V3(0.0, 5.0, kCarryHeight);
  s.start_yaw = kPi / 2;
  const double h = kCarryHeight, fast = kPi;
  s.lap = {moveLeg(V3(-3.5, 7.5, h)), moveLeg(V3(3.5, 7.5, h)), moveLeg(V3(3.5, 4.0, h)),
           moveLeg(V3(0.0, 3.0, h)),  moveLeg(V3(0.0, 0.0, h)), turnLeg(-kPi / 2, fast),
           moveLeg(V3(11.0, 0.0, h)), turnLeg(kPi, fast),       moveLeg(V3(-11.0, 0.0, h)),
           turnLeg(-kPi, fast),       moveLeg(V3(0.0, 0.0, h)), moveLeg(V3(0.0, 3.0, h)),
           moveLeg(V3(-3.5, 4.0, h)), moveLeg(V3(0.0, 5.0, h)), turnLeg(kPi, fast)};
  return s;
}

Scenario whiteWall() {
  Scenario s;
  s.name = "white_wall";
  s.description =
      "White-Wall: a 40 x 14 m hall; the walker strafes along a textureless white wall 1.5 m in "
      "front of the camera, which fills its view (no visual features); the other walls and "
      "pillars keep the LiDAR well constrained.";
  World& w = s.world;
  const int white =
      w.addMaterial(mat("white_paint", Texture::Kind::kConstant, 0.85, 0.0, 1.0, 41, 0.8));
  const int wall =
      w.addMaterial(mat("concrete", Texture::Kind::kValueNoise, 0.55, 0.5, 0.3, 42, 0.5));
  const int floor = w.addMaterial(mat("floor", Texture::Kind::kChecker, 0.45, 0.3, 0.5, 43, 0.3));
  const int ceiling =
      w.addMaterial(mat("ceiling", Texture::Kind::kValueNoise, 0.8, 0.2, 1.0, 44, 0.7));
  w.addBox(V3(-20.3, -7.3, -0.2), V3(20.3, 7.3, 0), floor);
  w.addBox(V3(-20.3, -7.3, 5.0), V3(20.3, 7.3, 5.2), ceiling);
  w.addBox(V3(-20.3, 7.0, 0), V3(20.3, 7.3, 5.0), white);
  w.addBox(V3(-20.3, -7.3, 0), V3(20.3, -7.0, 5.0), wall);
  w.addBox(V3(-20.3, -7.0, 0), V3(-20.0, 7.0, 5.0), wall);
  w.addBox(V3(20.0, -7.0, 0), V3(20.3, 7.0, 5.0), wall);
  for (int i = 0; i < 5; ++i)
    w.addBox(V3(-16 + 8 * i, -2.4, 0), V3(-15.4 + 8 * i, -1.8, 5.0), wall);
  w.addBox(V3(-6, -6.0, 0), V3(-3, -5.0, 1.2), wall);
  w.addBox(V3(8, -6.5, 0), V3(9.5, -4.5, 2.0), wall);
  w.build();
  s.env.ambient_light = 1.0;
  s.rig = defaultRig();
  s.start_p_W = V3(-15, 5.5, kCarryHeight);
  s.start_yaw = kPi / 2;  // facing the white wall (+y)
  const double h = kCarryHeight, face = kPi / 2;
  s.lap = {strafeLeg(V3(-5, 5.3, h), face), strafeLeg(V3(5, 5.7, h), face),
           strafeLeg(V3(15, 5.5, h), face), strafeLeg(V3(5, 5.3, h), face),
           strafeLeg(V3(-5, 5.7, h), face), strafeLeg(V3(-15, 5.5, h), face)};
  return s;
}

Scenario stairwell() {
  Scenario s;
  s.name = "stairwell";
  s.description =
      "Constrained-Environment: walking up a 6 x 3.2 m stair shaft (8 floors of 3 m, two flights "
      "of 10 steps per floor, landings at both ends, a solid divider between the flights).";
  World& w = s.world;
  const int wall =
      w.addMaterial(mat("concrete", Texture::Kind::kValueNoise, 0.55, 0.5, 0.3, 51, 0.5));
  const int step = w.addMaterial(mat("steps", Texture::Kind::kChecker, 0.5, 0.4, 0.3, 52, 0.4));
  const int floors = 8;
  const double fh = 3.0, top = floors * fh + 3.0;
  addShell(w, V3(0, 0, 0), V3(5.8, 3.2, top), 0.2, step, wall, wall);
  w.addBox(V3(1.4, 1.55, 0), V3(4.4, 1.65, top), wall);  // divider between the flights
  for (int f = 0; f < floors; ++f) {
    const double z0 = f * fh;
    for (int j = 0; j < 10; ++j) {
      // Flight A (south, y in [0, 1.55]) rises along +x; flight B (north) along -x.
      const double za = z0 + 0.15 * (j + 1), zb = z0 + 1.5 + 0.15 * (j + 1);
      w.addBox(V3(1.4 + 0.3 * j, 0.0, za - 0.35), V3(1.7 + 0.3 * j, 1.55, za), step);
      w.addBox(V3(4.1 - 0.3 * j, 1.65, zb - 0.35), V3(4.4 - 0.3 * j, 3.2, zb), step);
    }
    if (f > 0) w.addBox(V3(0.0, 0.0, z0 - 0.25), V3(1.4, 3.2, z0), step);  // west landing
    w.addBox(V3(4.4, 0.0, z0 + 1.25), V3(5.8, 3.2, z0 + 1.5), step);       // east landing
  }
  w.addBox(V3(0.0, 0.0, floors * fh - 0.25), V3(1.4, 3.2, floors * fh), step);
  w.build();
  s.env.ambient_light = 0.7;
  s.rig = defaultRig();
  s.walk_speed = 0.9;
  s.default_duration_s = 75.0;
  s.start_p_W = V3(0.7, 0.75, kCarryHeight);
  s.start_yaw = 0.0;
  const double h = kCarryHeight;
  for (int f = 0; f < floors; ++f) {
    const double z = f * fh + h;
    s.lap.push_back(moveLeg(V3(1.4, 0.75, z)));
    s.lap.push_back(moveLeg(V3(4.4, 0.75, z + 1.5)));
    s.lap.push_back(moveLeg(V3(5.1, 0.8, z + 1.5)));
    s.lap.push_back(moveLeg(V3(5.1, 2.4, z + 1.5)));
    s.lap.push_back(moveLeg(V3(4.4, 2.4, z + 1.5)));
    s.lap.push_back(moveLeg(V3(1.4, 2.4, z + 3.0)));
    s.lap.push_back(moveLeg(V3(0.7, 2.4, z + 3.0)));
    s.lap.push_back(moveLeg(V3(0.7, 0.75, z + 3.0)));
  }
  // At the top: turn round and walk back down (covers durations beyond the climb).
  s.lap.push_back(turnLeg(kPi, kPi));
  for (int f = floors - 1; f >= 0; --f) {
    const double z = f * fh + h;
    s.lap.push_back(moveLeg(V3(0.7, 2.4, z + 3.0)));
    s.lap.push_back(moveLeg(V3(1.4, 2.4, z + 3.0)));
    s.lap.push_back(moveLeg(V3(4.4, 2.4, z + 1.5)));
    s.lap.push_back(moveLeg(V3(5.1, 2.4, z + 1.5)));
    s.lap.push_back(moveLeg(V3(5.1, 0.8, z + 1.5)));
    s.lap.push_back(moveLeg(V3(4.4, 0.75, z + 1.5)));
    s.lap.push_back(moveLeg(V3(1.4, 0.75, z)));
    s.lap.push_back(moveLeg(V3(0.7, 0.75, z)));
  }
  return s;
}

Scenario dust() {
  Scenario s;
  s.name = "dust";
  s.description =
      "Dust: UAV flight around a 4 m wide, 3.5 m high rectangular cave loop (34 x 29 m) with rock "
      "outcrops; airborne dust gives spurious LiDAR returns 0.5-2 m from the sensor and haze "
      "(low contrast) in the images lit by the UAV's own lamp.";
  World& w = s.world;
  const int rock = w.addMaterial(mat("rock", Texture::Kind::kValueNoise, 0.45, 0.6, 0.25, 61, 0.4));
  const int rock2 =
      w.addMaterial(mat("rock_dark", Texture::Kind::kValueNoise, 0.3, 0.5, 0.12, 62, 0.3));
  // Tunnel = outer shell [-2, 32] x [-2, 27] minus an inner block [2, 28] x [2, 23].
  addShell(w, V3(-2, -2, 0), V3(32, 27, 3.5), 0.3, rock, rock, rock);
  w.addBox(V3(2, 2, 0), V3(28, 23, 3.5), rock);
  // Rock outcrops (fixed layout) protruding <= 0.6 m from the walls, and fallen boulders.
  Rng layout(0xD057, "cave");
  auto outcrops = [&](double x0, double x1, double y_wall, double dir, bool along_x) {
    for (double a = x0; a < x1; a += layout.uniform(1.5, 3.5)) {
      const double len = layout.uniform(0.4, 1.4), depth = layout.uniform(0.15, 0.6);
      const double z0 = layout.uniform(0.0, 2.0), z1 = z0 + layout.uniform(0.5, 1.5);
      const double w0 = y_wall, w1 = y_wall + dir * depth;
      const double lo = std::min(w0, w1), hi = std::max(w0, w1);
      const int m = layout.bernoulli(0.5) ? rock : rock2;
      if (along_x) {
        w.addBox(V3(a, lo, z0), V3(a + len, hi, std::min(3.5, z1)), m);
      } else {
        w.addBox(V3(lo, a, z0), V3(hi, a + len, std::min(3.5, z1)), m);
      }
    }
  };
  outcrops(-1.5, 31, -2.0, +1, true);     // south outer wall
  outcrops(3, 27, 2.0, -1, true);         // south inner wall
  outcrops(-1.5, 31, 27.0, -1, true);     // north outer wall
  outcrops(3, 27, 23.0, +1, true);        // north inner wall
  outcrops(-1.5, 26.5, -2.0, +1, false);  // west outer
  outcrops(3, 22, 2.0, -1, false);        // west inner
  outcrops(-1.5, 26.5, 32.0, -1, false);  // east outer
  outcrops(3, 22, 28.0, +1, false);       // east inner
  w.addCylinder(V2(15, -1.2), 0.5, 0.0, 0.7, rock2);
  w.addCylinder(V2(31.0, 12), 0.6, 0.0, 0.9, rock2);
  w.addCylinder(V2(10, 26.0), 0.45, 2.9, 3.5, rock2);  // stalactite
  w.build();
  s.env.ambient_light = 0.04;
  s.env.headlamp = 1.3;
  s.env.headlamp_range = 6.0;
  s.env.haze_extinction = 0.25;
  s.env.haze_airlight = 0.3;
  s.rig = defaultRig();
  s.rig.camera.exposure_gain = 1.2;
  s.rig.lidar.dust_return_probability = 0.06;
  s.default_motion = "uav";
  s.start_p_W = V3(0.0, 0.0, 0.3);  // resting on the floor
  s.start_yaw = 0.0;
  s.lap = {moveLeg(V3(0.0, 0.0, 1.6)),   moveLeg(V3(15.0, 0.2, 1.9)),  moveLeg(V3(30.0, 0.0, 1.5)),
           moveLeg(V3(30.2, 12.5, 2.0)), moveLeg(V3(30.0, 25.0, 1.6)), moveLeg(V3(15.0, 24.8, 1.3)),
           moveLeg(V3(0.0, 25.0, 1.7)),  moveLeg(V3(-0.2, 12.5, 1.9)), moveLeg(V3(0.0, 0.0, 1.6))};
  return s;
}

}  // namespace

std::vector<std::string> scenarioNames() {
  return {"corridor", "courtyard", "dark_room", "dust", "stairwell", "white_wall"};
}

Scenario makeScenario(const std::string& name) {
  if (name == "corridor") return corridor();
  if (name == "courtyard") return courtyard();
  if (name == "dark_room") return darkRoom();
  if (name == "dust") return dust();
  if (name == "stairwell") return stairwell();
  if (name == "white_wall") return whiteWall();
  std::string valid;
  for (const auto& n : scenarioNames()) valid += (valid.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown scenario '" + name + "' (valid: " + valid + ")");
}

Trajectory makeScenarioTrajectory(const Scenario& s, const std::string& motion, double duration_s) {
  if (motion != "walk" && motion != "uav") {
    throw std::invalid_argument("unknown motion '" + motion + "' (valid: walk, uav)");
  }
  if (!(duration_s > 0.0)) throw std::invalid_argument("duration must be > 0 s");
  const bool uav = motion == "uav";
  const double speed = uav ? s.uav_speed : s.walk_speed;
  const double knot_dt = 0.5;
  RouteBuilder b(knot_dt, s.start_p_W, s.start_yaw, kStaticStartS);
  const double end_rest = 2.0;
  size_t leg = 0;
  while (b.elapsed() < duration_s - end_rest) {
    s.lap[leg % s.lap.size()](b, speed);
    ++leg;
  }
  b.hold(end_rest);
  return uav ? makeUavTrajectory(b, kStaticStartS, s.rig.imu.gravity)
             : makeWalkTrajectory(b, kStaticStartS);
}

}  // namespace superodom::sim
