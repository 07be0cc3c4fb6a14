#include "agv/planner/scan_mapper.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "agv/planner/dstar_lite.hpp"

using namespace agv::planner;

namespace {

/// A synthetic scan: 181 beams over -90..90 deg; `wall_x` is a wall across the view at that
/// distance ahead (beams that would pass it end there), no echo otherwise.
std::vector<float> wallScan(double wall_x, double half_width) {
  std::vector<float> ranges(181, std::numeric_limits<float>::infinity());
  for (int i = 0; i < 181; ++i) {
    const double a = (i - 90) * std::numbers::pi / 180.0;
    if (std::cos(a) <= 1e-6) continue;
    const double r = wall_x / std::cos(a);
    if (std::abs(r * std::sin(a)) <= half_width) ranges[static_cast<std::size_t>(i)] = static_cast<float>(r);
  }
  return ranges;
}

constexpr double kMin = -std::numbers::pi / 2, kInc = std::numbers::pi / 180.0;

}  // namespace

TEST_CASE("a sensed wall becomes lethal, its surroundings costlier, and the change goes to the planner",
          "[planner][mapper]") {
  OccupancyGrid map(100, 60, 0.1);  // 10 x 6 m of 10 cm cells, origin (0, 0)
  ScanMapperOptions o;
  o.max_range_m = 8.0;
  o.inflation.inscribed_radius_m = 0.2;
  o.inflation.inflation_radius_m = 0.6;
  ScanMapper mapper(map, o);
  const Pose2 pose{1.0, 3.0, 0.0};  // looking along +x
  const auto changes = mapper.integrate(pose, wallScan(4.0, 1.0), kMin, kInc);
  REQUIRE_FALSE(changes.empty());
  const Cell wall = *mapper.obstacles().worldToCell({5.0 + 0.05, 3.0});
  CHECK(mapper.obstacles().cost(wall) == kLethalCost);
  CHECK(mapper.costs().cost(wall) == kLethalCost);
  const Cell near = *mapper.obstacles().worldToCell({4.85, 3.0});
  CHECK(mapper.costs().cost(near) >= kInscribedCost);  // 0.2 m: within the inscribed radius
  const Cell graded = *mapper.obstacles().worldToCell({4.65, 3.0});
  CHECK(mapper.costs().cost(graded) > kFreeCost);  // darker near the obstacle
  CHECK(mapper.costs().cost(graded) < kInscribedCost);
  const Cell behind_vehicle = *mapper.obstacles().worldToCell({0.5, 3.0});
  CHECK(mapper.costs().cost(behind_vehicle) == kFreeCost);
  // The changes are exactly the cells whose planner cost changed.
  for (const CellChange& c : changes) CHECK(mapper.costs().cost(c.cell) == c.cost);
  // The same scan again changes nothing: nothing is handed to the planner.
  CHECK(mapper.integrate(pose, wallScan(4.0, 1.0), kMin, kInc).empty());
  CHECK(mapper.lastChangedCells() == 0);

  // The planner re-plans around it from the changes alone.
  DStarLite planner(map);
  planner.setGoal(*map.worldToCell({8.0, 3.0}));
  planner.setStart(*map.worldToCell({1.0, 3.0}));
  const PlanResult before = planner.plan();
  REQUIRE(before.found());
  planner.updateCells(changes);
  const PlanResult after = planner.plan();
  REQUIRE(after.found());
  CHECK(after.cost > before.cost);
  for (const Cell c : after.path) CHECK(mapper.costs().cost(c) < kInscribedCost);
}

TEST_CASE("an obstacle that moves away is cleared, the static map never is", "[planner][mapper]") {
  OccupancyGrid map(80, 40, 0.1);
  for (int y = 0; y < 40; ++y) map.setCost({70, y}, kLethalCost);  // a static wall at x = 7.0..7.1 m
  ScanMapperOptions o;
  o.max_range_m = 10.0;
  ScanMapper mapper(map, o);
  const Pose2 pose{1.0, 2.0, 0.0};
  mapper.integrate(pose, wallScan(2.0, 0.5), kMin, kInc);  // a person 2 m ahead
  const Cell person = *map.worldToCell({3.05, 2.0});
  REQUIRE(mapper.obstacles().cost(person) == kLethalCost);
  // The person walked off: the beams now reach the static wall 6 m ahead; a few scans of free
  // space outweigh the one sighting.
  std::vector<CellChange> changes;
  for (int i = 0; i < 4; ++i) {
    auto c = mapper.integrate(pose, wallScan(6.0, 3.0), kMin, kInc);
    changes.insert(changes.end(), c.begin(), c.end());
  }
  CHECK(mapper.obstacles().cost(person) == kFreeCost);
  CHECK_FALSE(changes.empty());
  CHECK(mapper.obstacles().cost({70, 20}) == kLethalCost);
  // Beams without echo pass the static wall's cells? They cannot clear them.
  mapper.integrate(pose, std::vector<float>(181, std::numeric_limits<float>::infinity()), kMin, kInc);
  CHECK(mapper.obstacles().cost({70, 20}) == kLethalCost);
}

TEST_CASE("out of view, an obstacle that moved in is forgotten, one that was there when first seen is kept",
          "[planner][mapper]") {
  OccupancyGrid map(60, 60, 0.1);
  ScanMapperOptions o;
  o.max_range_m = 5.0;
  ScanMapper mapper(map, o);
  const double inf = std::numeric_limits<float>::infinity();
  // Looking east along a narrow fan: the floor ahead is seen free (no echo within 5 m)...
  std::vector<float> fan(181, 0.0f);  // 0: closer than the minimum range, ignored
  for (int i = 80; i <= 100; ++i) fan[static_cast<std::size_t>(i)] = static_cast<float>(inf);
  const Pose2 east{1.0, 2.0, 0.0}, north{1.0, 2.0, std::numbers::pi / 2}, away{1.0, 2.0, -3 * std::numbers::pi / 4};
  mapper.integrate(east, fan, kMin, kInc);
  // ... then a person steps into it, 2 m ahead (only the beams that hit are kept: the others
  // would see the rest of the floor).
  const auto echoesOnly = [](std::vector<float> r) {
    for (float& x : r) x = std::isfinite(x) ? x : 0.0f;
    return r;
  };
  mapper.integrate(east, echoesOnly(wallScan(2.0, 0.2)), kMin, kInc);
  const Cell person = *map.worldToCell({3.05, 2.0});
  REQUIRE(mapper.obstacles().cost(person) == kLethalCost);
  // To the north, a rack that no beam had passed before: an obstacle from its first sighting.
  mapper.integrate(north, echoesOnly(wallScan(1.5, 0.2)), kMin, kInc);
  const Cell rack = *map.worldToCell({1.0, 3.55});
  REQUIRE(mapper.obstacles().cost(rack) == kLethalCost);
  // Looking south-west, both out of view: neither is seen nor passed by a beam.
  const std::vector<float> nothing(181, static_cast<float>(inf));
  for (int i = 0; i < 10; ++i) mapper.integrate(away, nothing, kMin, kInc);
  CHECK(mapper.forgetStale(25).empty());  // seen 10 scans ago: not stale yet
  CHECK(mapper.obstacles().cost(person) == kLethalCost);
  for (int i = 0; i < 20; ++i) mapper.integrate(away, nothing, kMin, kInc);
  const auto changes = mapper.forgetStale(25);
  CHECK_FALSE(changes.empty());
  CHECK(mapper.obstacles().cost(person) != kLethalCost);  // it may have walked off
  CHECK(mapper.costs().cost(person) < kInscribedCost);
  // The rack stays: a goal walled in by it stays walled in, however long the vehicle looks away.
  CHECK(mapper.obstacles().cost(rack) == kLethalCost);
  CHECK(mapper.costs().cost(rack) == kLethalCost);
}

TEST_CASE("what was sensed under another vehicle of the fleet is cleared once traffic control places it there",
          "[planner][mapper]") {
  OccupancyGrid map(60, 40, 0.1);
  ScanMapper mapper(map, {});
  const Pose2 pose{1.0, 2.0, 0.0};
  // Before the fleet has said where the others stand (start-up), a vehicle 2 m ahead is an echo.
  mapper.integrate(pose, wallScan(2.0, 0.3), kMin, kInc);
  const Cell body = *map.worldToCell({3.05, 2.0});
  REQUIRE(mapper.obstacles().cost(body) == kLethalCost);
  // Now its footprint is known: its cells are its body, not an obstacle of the map, and the next
  // scan (the same echoes) neither marks them again nor leaves them marked.
  mapper.setIgnoredBoxes({IgnoredBox{{3.4, 2.0, 0.0}, 0.6, 0.5}});
  const auto changes = mapper.integrate(pose, wallScan(2.0, 0.3), kMin, kInc);
  CHECK_FALSE(changes.empty());
  CHECK(mapper.obstacles().cost(body) != kLethalCost);
  CHECK(mapper.costs().cost(body) < kInscribedCost);
  // Outside the box what is sensed stays: a wall to the side, seen alike before and after.
  mapper.setIgnoredBoxes({});
  mapper.integrate(pose, wallScan(2.0, 0.3), kMin, kInc);
  mapper.setIgnoredBoxes({IgnoredBox{{3.4, 4.0, 0.0}, 0.6, 0.5}});
  mapper.integrate(pose, wallScan(2.0, 0.3), kMin, kInc);
  CHECK(mapper.obstacles().cost(body) == kLethalCost);
}

TEST_CASE("unknown cells become known as the scanner sees them", "[planner][mapper]") {
  OccupancyGrid map(50, 50, 0.1, {}, kUnknownCost);
  ScanMapperOptions o;
  o.max_range_m = 3.0;
  o.inflation.inflation_radius_m = 0.3;
  ScanMapper mapper(map, o);
  mapper.integrate({2.5, 2.5, 0.0}, wallScan(1.0, 0.2), kMin, kInc);
  CHECK(mapper.obstacles().cost(*map.worldToCell({3.0, 2.5})) == kFreeCost);    // seen through
  CHECK(mapper.obstacles().cost(*map.worldToCell({3.55, 2.5})) == kLethalCost); // the hit
  CHECK(mapper.obstacles().cost(*map.worldToCell({1.0, 2.5})) == kUnknownCost); // behind: not seen
}

TEST_CASE("the scanner mount offset and beams leaving the map", "[planner][mapper]") {
  OccupancyGrid map(40, 40, 0.1);
  ScanMapperOptions o;
  o.mount_x_m = 0.5;             // half a metre ahead of the vehicle's centre
  o.mount_yaw_rad = std::numbers::pi;  // looking backwards
  ScanMapper mapper(map, o);
  // Vehicle at (2, 2) heading +x; the scanner at (2.5, 2) looking along -x sees a wall 1 m away.
  mapper.integrate({2.0, 2.0, 0.0}, wallScan(1.0, 0.3), kMin, kInc);
  CHECK(mapper.obstacles().cost(*map.worldToCell({1.45, 2.0})) == kLethalCost);
  // Beams far beyond the map end at its border without harm.
  CHECK_NOTHROW(mapper.integrate({0.05, 0.05, 0.0}, std::vector<float>(181, 100.0f), kMin, kInc));
}

TEST_CASE("echoes on the face of a known wall do not grow it into the free cells before it", "[planner][mapper]") {
  // A known wall of 30 cm cells whose face is at x = 3.0 m; the echoes land on the face, a few
  // millimetres short of it (range noise): they belong to the wall, not to the free cell before.
  OccupancyGrid map(20, 20, 0.3);
  for (int y = 0; y < 20; ++y) map.setCost({10, y}, kLethalCost);  // x in [3.0, 3.3)
  ScanMapperOptions o;
  o.max_range_m = 8.0;
  ScanMapper snapped(map, o);
  o.static_snap_m = 0.0;
  ScanMapper raw(map, o);
  const Pose2 pose{1.0, 3.0, 0.0};
  const auto scan = wallScan(1.995, 0.9);  // 5 mm short of the face
  for (int i = 0; i < 3; ++i) {
    snapped.integrate(pose, scan, kMin, kInc);
    raw.integrate(pose, scan, kMin, kInc);
  }
  const auto before = map.worldToCell({2.9, 3.0});
  REQUIRE(before);
  CHECK(snapped.obstacles().cost(*before) != kLethalCost);
  CHECK(raw.obstacles().cost(*before) == kLethalCost);  // what the snap prevents
  // An obstacle 20 cm before the wall is still an obstacle.
  snapped.integrate(pose, wallScan(1.8, 0.9), kMin, kInc);
  snapped.integrate(pose, wallScan(1.8, 0.9), kMin, kInc);
  CHECK(snapped.obstacles().cost(*map.worldToCell({2.85, 3.0})) == kLethalCost);
}
