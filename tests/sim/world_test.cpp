#include "agv/sim/scenario.hpp"
#include "agv/sim/world.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

using namespace agv::sim;
using agv::planner::kLethalCost;

namespace {

/// A 10 x 6 m room of 5 cm cells with walls all round.
World room() {
  OccupancyGrid g(200, 120, 0.05);
  for (int x = 0; x < 200; ++x) {
    g.setCost({x, 0}, kLethalCost);
    g.setCost({x, 119}, kLethalCost);
  }
  for (int y = 0; y < 120; ++y) {
    g.setCost({0, y}, kLethalCost);
    g.setCost({199, y}, kLethalCost);
  }
  return World(g);
}

/// The first obstacle cell along a ray, walked cell by cell over the whole truth grid (the plain
/// walk that the world's block skipping must agree with), or infinity within `max_range`.
double walkedRay(const OccupancyGrid& g, agv::planner::Point2 from, double angle, double max_range) {
  const double inf = std::numeric_limits<double>::infinity();
  const double res = g.resolution();
  const double du = std::cos(angle), dv = -std::sin(angle);
  const double u = (from.x - g.origin().x) / res, v = g.height() - (from.y - g.origin().y) / res;
  int cx = static_cast<int>(std::floor(u)), cy = static_cast<int>(std::floor(v));
  const int sx = du > 0 ? 1 : -1, sy = dv > 0 ? 1 : -1;
  const double tdx = du != 0 ? std::abs(res / du) : inf, tdy = dv != 0 ? std::abs(res / dv) : inf;
  double tx = du != 0 ? ((sx > 0 ? (cx + 1 - u) : (u - cx)) * tdx) : inf;
  double ty = dv != 0 ? ((sy > 0 ? (cy + 1 - v) : (v - cy)) * tdy) : inf;
  for (double t = 0.0; t <= max_range;) {
    if (!g.inBounds({cx, cy})) return inf;
    if (g.cost({cx, cy}) == kLethalCost) return t;
    if (tx < ty) {
      t = tx;
      tx += tdx;
      cx += sx;
    } else {
      t = ty;
      ty += tdy;
      cy += sy;
    }
  }
  return inf;
}

}  // namespace

TEST_CASE("ray casting crosses open blocks in one step and finds the same first obstacle cell as the walk cell by cell",
          "[sim][world]") {
  // A 30 x 20 m site of 5 cm cells: no outer wall (rays leave the grid), 60 boxes of 1-9 cells
  // scattered over it (blocks of every kind: empty, with a box in a corner, cut by a box's edge).
  OccupancyGrid g(600, 400, 0.05);
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> xs(0, 599), ys(0, 399), size(1, 9);
  for (int b = 0; b < 60; ++b) {
    const int x0 = xs(rng), y0 = ys(rng), w = size(rng), h = size(rng);
    for (int y = y0; y < std::min(400, y0 + h); ++y) {
      for (int x = x0; x < std::min(600, x0 + w); ++x) g.setCost({x, y}, kLethalCost);
    }
  }
  World w(g);
  w.addBox({{12.0, 8.0}, {12.6, 8.3}});  // added later: its blocks are marked too
  std::uniform_real_distribution<double> px(0.0, 30.0), py(0.0, 20.0), angle(-std::numbers::pi, std::numbers::pi);
  int hits = 0, misses = 0;
  for (int i = 0; i < 20000; ++i) {
    const agv::planner::Point2 from{px(rng), py(rng)};
    // Axis-parallel rays too (one of the steps is infinite).
    const double a = i % 50 == 0 ? (i / 50 % 4) * std::numbers::pi / 2 : angle(rng);
    const double range = i % 3 == 0 ? 4.0 : 40.0;
    const double want = walkedRay(w.truth(), from, a, range);
    const double got = w.raycast(from, a, range);
    INFO("ray " << i << " from (" << from.x << ", " << from.y << ") at " << a << " rad");
    if (std::isinf(want)) {
      REQUIRE(std::isinf(got));
      ++misses;
    } else {
      REQUIRE(got == Approx(want).margin(1e-9));
      ++hits;
    }
  }
  CHECK(hits > 5000);
  CHECK(misses > 1000);
}

TEST_CASE("ray casting finds walls, hidden boxes, moving discs and other vehicles", "[sim][world]") {
  World w = room();
  // From the middle (5, 3) east: the inner face of the east wall is at x = 9.95.
  CHECK(w.raycast({5.0, 3.0}, 0.0, 20.0) == Approx(4.95).margin(1e-9));
  CHECK(w.raycast({5.0, 3.0}, std::numbers::pi / 2, 20.0) == Approx(2.95).margin(1e-9));
  CHECK(std::isinf(w.raycast({5.0, 3.0}, 0.0, 4.0)));  // beyond the range: no echo
  w.addBox({{7.0, 2.5}, {7.5, 3.5}});
  CHECK(w.raycast({5.0, 3.0}, 0.0, 20.0) == Approx(2.0).margin(0.051));
  MovingObstacle person;
  person.radius_m = 0.25;
  person.waypoints = {{6.0, 3.0}};
  w.addMovingObstacle(person);
  CHECK(w.raycast({5.0, 3.0}, 0.0, 20.0) == Approx(0.75).margin(1e-9));
  SimVehicle other;
  other.pose = {5.0, 1.5, 0.0};  // below, footprint 0.8 x 0.6
  w.addVehicle(other);
  CHECK(w.raycast({5.0, 3.0}, -std::numbers::pi / 2, 20.0) == Approx(1.2).margin(1e-9));
  CHECK(std::isinf(w.raycast({5.0, 3.0}, -std::numbers::pi / 2, 1.0)));
  CHECK(w.raycast({5.0, 3.0}, -std::numbers::pi / 2, 20.0, 0) == Approx(2.95).margin(1e-9));  // ignoring itself
}

TEST_CASE("moving obstacles follow their waypoint loop at their speed", "[sim][world]") {
  World w = room();
  MovingObstacle o;
  o.speed_m_s = 1.0;
  o.waypoints = {{1, 1}, {3, 1}, {3, 2}};
  w.addMovingObstacle(o);
  w.step(1.5);
  CHECK(w.movingObstacles()[0].position.x == Approx(2.5));
  w.step(1.0);  // 0.5 to the corner, then 0.5 up
  CHECK(w.movingObstacles()[0].position.x == Approx(3.0));
  CHECK(w.movingObstacles()[0].position.y == Approx(1.5));
  w.step(0.5 + std::hypot(2.0, 1.0));  // on to the last waypoint and back to the first
  CHECK(w.movingObstacles()[0].position.x == Approx(1.0));
  CHECK(w.movingObstacles()[0].position.y == Approx(1.0));
}

TEST_CASE("a moving obstacle whose waypoints coincide stands still (a step returns)", "[sim][world]") {
  World w = room();
  MovingObstacle o;
  o.speed_m_s = 0.5;
  o.waypoints = {{2, 1.5}, {2, 1.5}};
  w.addMovingObstacle(o);
  w.step(1.0);
  w.step(30.0);
  CHECK(w.movingObstacles()[0].position.x == Approx(2.0));
  CHECK(w.movingObstacles()[0].position.y == Approx(1.5));
}

TEST_CASE("vehicles move by their wheel speeds (differential drive)", "[sim][world]") {
  World w = room();
  SimVehicle v;
  v.params.wheel_radius_m = 0.1;
  v.params.gear_ratio = 10.0;
  v.params.wheel_base_m = 0.5;
  v.pose = {2.0, 3.0, 0.0};
  const std::size_t i = w.addVehicle(v);
  // 0.5 m/s: 477.46 r/min on the left, mirrored on the right.
  const double rpm = 0.5 / (2 * std::numbers::pi * 0.1) * 60 * 10;
  w.vehicles()[i].left_rpm = rpm;
  w.vehicles()[i].right_rpm = -rpm;
  for (int k = 0; k < 100; ++k) w.step(0.02);
  CHECK(w.vehicles()[i].pose.x == Approx(3.0).margin(1e-6));
  CHECK(w.vehicles()[i].pose.y == Approx(3.0).margin(1e-9));
  // Turn on the spot: both motors the same way.
  w.vehicles()[i].right_rpm = rpm;
  const double quarter_s = (std::numbers::pi / 2) * 0.25 / 0.5;  // angle * (b/2) / v
  const int steps = 100;
  for (int k = 0; k < steps; ++k) w.step(quarter_s / steps);
  CHECK(w.vehicles()[i].pose.theta == Approx(-std::numbers::pi / 2).margin(1e-9));
  CHECK(w.vehicles()[i].pose.x == Approx(3.0).margin(1e-6));
  CHECK(w.scannerPose(i).y == Approx(3.0 - 0.3).margin(1e-6));
}

TEST_CASE("collisions: walls, boxes, moving discs, other vehicles", "[sim][world]") {
  World w = room();
  SimVehicle v;
  v.pose = {5.0, 3.0, 0.0};
  const std::size_t i = w.addVehicle(v);
  CHECK_FALSE(w.collides(i));
  w.vehicles()[i].pose = {0.3, 3.0, 0.0};  // its back through the west wall
  CHECK(w.collides(i));
  w.vehicles()[i].pose = {5.0, 3.0, 0.0};
  w.addBox({{5.3, 2.9}, {5.6, 3.1}});
  CHECK(w.collides(i));
  World w2 = room();
  const std::size_t j = w2.addVehicle(v);
  MovingObstacle near;
  near.radius_m = 0.3;
  near.waypoints = {{5.0, 3.55}};
  w2.addMovingObstacle(near);
  CHECK(w2.collides(j));
  World w3 = room();
  const std::size_t a = w3.addVehicle(v);
  SimVehicle b = v;
  b.pose = {5.7, 3.0, std::numbers::pi / 4};
  w3.addVehicle(b);
  CHECK(w3.collides(a));
}

TEST_CASE("reflectors are seen in range and line of sight", "[sim][world]") {
  World w = room();
  w.addReflector({0.1, 0.1});
  w.addReflector({9.9, 0.1});
  w.addReflector({9.9, 5.9});
  w.addReflector({0.1, 5.9});
  CHECK(w.visibleReflectors({5.0, 3.0}, 30.0) == 4);
  CHECK(w.visibleReflectors({1.0, 1.0}, 4.0) == 1);
  w.addBox({{8.5, 4.5}, {9.5, 5.5}});  // hides the north-east one from the middle
  CHECK(w.visibleReflectors({5.0, 3.0}, 30.0) == 3);
  SimVehicle carrier;
  carrier.pose = {5.0, 3.0, 0.0};
  const std::size_t own = w.addVehicle(carrier);
  CHECK(w.visibleReflectors({5.0, 3.0}, 30.0, own) == 3);  // its own body does not hide them
  CHECK(w.visibleReflectors({5.0, 3.0}, 30.0) == 0);       // seen from inside another body: hidden
}
