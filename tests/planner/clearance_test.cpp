#include "agv/planner/clearance.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

using namespace agv::planner;

namespace {

constexpr double kPi = std::numbers::pi;
const Footprint kFoot{0.4, 0.3};  // turn sweep radius hypot(0.4, 0.3) + 0.1 = 0.6 m

/// 4 m x 4 m of 0.1 m cells, free.
OccupancyGrid field() { return OccupancyGrid(40, 40, 0.1, {0.0, 0.0}); }

void put(OccupancyGrid& g, Point2 p, std::uint8_t cost = kLethalCost) {
  const auto c = g.worldToCell(p);
  REQUIRE(c);
  g.setCost(*c, cost);
}

/// One beam at `angle` with range `r` (the scan's storage lives in the caller).
struct Beam {
  std::vector<float> ranges;
  RangeScan scan;
  Beam(double angle, double r) : ranges{static_cast<float>(r)}, scan{ranges, angle, 0.0} {}
};

/// Points every 0.1 m on cell centres from (x0, y) to (x1, y).
std::vector<Point2> straight(double x0, double x1, double y) {
  std::vector<Point2> p;
  for (double x = x0; x <= x1 + 1e-9; x += 0.1) p.push_back({x, y});
  return p;
}

}  // namespace

TEST_CASE("rearClear: the strip reversing 0.35 m behind the footprint, blocked exactly at its end", "[clearance]") {
  OccupancyGrid g = field();
  const Pose2 pose{2.0, 2.0, 0.0};  // rear at x = 1.6, the strip reaches x = 1.25
  CHECK(rearClear(g, pose, kFoot));
  put(g, {1.15, 2.05});  // the cell [1.1, 1.2): beyond the strip
  CHECK(rearClear(g, pose, kFoot));
  CHECK_FALSE(rearClear(g, pose, kFoot, 0.45));  // reversing further reaches it
  put(g, {1.25, 2.05});  // the cell [1.2, 1.3): the strip's last row
  CHECK_FALSE(rearClear(g, pose, kFoot));

  OccupancyGrid side = field();
  put(side, {1.45, 2.45});  // y in [2.4, 2.5): beyond half width + 0.05 = 2.35
  CHECK(rearClear(side, pose, kFoot));
  put(side, {1.45, 2.35});  // y in [2.3, 2.4): inside
  CHECK_FALSE(rearClear(side, pose, kFoot));

  SECTION("the heading decides what is behind") {
    OccupancyGrid h = field();
    put(h, {1.25, 2.05});
    CHECK_FALSE(rearClear(h, {2.0, 2.0, 0.0}, kFoot));
    CHECK(rearClear(h, {2.0, 2.0, kPi}, kFoot));  // facing -x: that cell is ahead
    put(h, {2.75, 2.05});
    CHECK_FALSE(rearClear(h, {2.0, 2.0, kPi}, kFoot));
  }
  SECTION("off the map is not clear, an obstacle in front does not matter") {
    OccupancyGrid b = field();
    CHECK_FALSE(rearClear(b, {0.6, 2.0, 0.0}, kFoot));  // the strip reaches x = -0.15
    CHECK(rearClear(b, {0.8, 2.0, 0.0}, kFoot));        // ... here x = 0.05
    put(b, {1.35, 2.05});
    CHECK(rearClear(b, {0.8, 2.0, 0.0}, kFoot));
  }
}

TEST_CASE("turnSweepClear: the map inside the 0.6 m sweep circle, by the cell's nearest point", "[clearance]") {
  const Pose2 pose{2.05, 2.05, 0.0};  // a cell centre
  const RangeScan none{};
  CHECK(turnSweepRadiusM(kFoot) == Approx(0.6));
  OccupancyGrid g = field();
  CHECK(turnSweepClear(none, g, pose, kFoot, 0.3));
  put(g, {2.75, 2.05});  // nearest point 0.65 m away
  CHECK(turnSweepClear(none, g, pose, kFoot, 0.3));
  put(g, {2.55, 2.55});  // diagonal: 0.45, 0.45 -> 0.636 m
  CHECK(turnSweepClear(none, g, pose, kFoot, 0.3));
  OccupancyGrid behind = g;
  put(behind, {1.45, 2.05});  // behind, nearest point 0.55 m: the scanner cannot see it, the map does
  CHECK_FALSE(turnSweepClear(none, behind, pose, kFoot, 0.3));
  OccupancyGrid diagonal = g;
  put(diagonal, {2.45, 2.45});  // 0.35, 0.35 -> 0.495 m
  CHECK_FALSE(turnSweepClear(none, diagonal, pose, kFoot, 0.3));
  OccupancyGrid graded = g;
  put(graded, {2.15, 2.05}, kInscribedCost);  // only lethal cells count
  CHECK(turnSweepClear(none, graded, pose, kFoot, 0.3));
}

TEST_CASE("turnSweepClear: echoes of the scan inside the circle, the scanner mounted ahead", "[clearance]") {
  const OccupancyGrid g = field();
  const Pose2 pose{2.05, 2.05, 0.0};
  // Straight ahead: at 0.3 + r from the centre, inside for r < 0.3.
  CHECK_FALSE(turnSweepClear(Beam(0.0, 0.25).scan, g, pose, kFoot, 0.3));
  CHECK(turnSweepClear(Beam(0.0, 0.35).scan, g, pose, kFoot, 0.3));
  // To the side of the scanner: hypot(0.3, r).
  CHECK_FALSE(turnSweepClear(Beam(kPi / 2, 0.5).scan, g, pose, kFoot, 0.3));   // 0.583
  CHECK(turnSweepClear(Beam(kPi / 2, 0.55).scan, g, pose, kFoot, 0.3));        // 0.626
  CHECK(turnSweepClear(Beam(0.0, 0.0).scan, g, pose, kFoot, 0.3));             // no echo
  CHECK(turnSweepClear(Beam(0.0, std::numeric_limits<double>::quiet_NaN()).scan, g, pose, kFoot, 0.3));
  SECTION("off the map does not count (a border is not an obstacle)") {
    CHECK(turnSweepClear(RangeScan{}, g, {0.05, 0.05, 0.0}, kFoot, 0.3));
  }
}

TEST_CASE("obstacleAheadM: straight ahead without a path, within the corridor and the horizon", "[clearance]") {
  const Pose2 pose{1.0, 2.0, 0.0};
  const std::vector<Point2> no_path;
  CHECK(obstacleAheadM(Beam(0.0, 1.0).scan, pose, no_path, kFoot, 0.3, 2.5) == Approx(1.0));
  // Half width of the corridor 0.3 + 0.02.
  CHECK(obstacleAheadM(Beam(std::atan2(0.3, 1.0), std::hypot(1.0, 0.3)).scan, pose, no_path, kFoot, 0.3, 2.5) ==
        Approx(1.0));
  CHECK(std::isinf(obstacleAheadM(Beam(std::atan2(0.35, 1.0), std::hypot(1.0, 0.35)).scan, pose, no_path, kFoot, 0.3, 2.5)));
  CHECK(std::isinf(obstacleAheadM(Beam(0.0, 2.6).scan, pose, no_path, kFoot, 0.3, 2.5)));  // beyond the horizon
  CHECK(std::isinf(obstacleAheadM(Beam(kPi, 1.0).scan, pose, no_path, kFoot, 0.3, 2.5)));   // behind the scanner
  CHECK(std::isinf(obstacleAheadM(RangeScan{}, pose, no_path, kFoot, 0.3, 2.5)));
}

TEST_CASE("obstacleAheadM: along the path, so that a wall beyond a bend does not count", "[clearance]") {
  const Pose2 pose{1.0, 2.0, 0.0};
  const std::vector<Point2> ahead{{1.0, 2.0}, {3.5, 2.0}};
  CHECK(obstacleAheadM(Beam(0.0, 1.0).scan, pose, ahead, kFoot, 0.3, 2.5) == Approx(1.0));
  // The path bends left 1 m ahead: an echo straight on at 1.5 m from the scanner is 0.8 m off it.
  const std::vector<Point2> bend{{1.0, 2.0}, {2.0, 2.0}, {2.0, 4.0}};
  CHECK(std::isinf(obstacleAheadM(Beam(0.0, 1.5).scan, pose, bend, kFoot, 0.3, 2.5)));
  // On the bend's second leg at (2, 3): 2 m along the path, less the mount.
  CHECK(obstacleAheadM(Beam(std::atan2(1.0, 0.7), std::hypot(0.7, 1.0)).scan, pose, bend, kFoot, 0.3, 2.5) ==
        Approx(1.7));
  // The bumper: 0.15 m straight ahead of the scanner counts whatever the path.
  const std::vector<Point2> left{{1.0, 2.0}, {1.0, 4.0}};
  CHECK(obstacleAheadM(Beam(0.0, 0.15).scan, pose, left, kFoot, 0.3, 2.5) == Approx(0.15));
  CHECK(std::isinf(obstacleAheadM(Beam(0.0, 0.25).scan, pose, left, kFoot, 0.3, 2.5)));
}

TEST_CASE("wayAheadClear: every point after the vehicle's segment below the cost", "[clearance]") {
  OccupancyGrid g = field();
  const std::vector<Point2> path = straight(0.55, 3.45, 2.05);
  const Point2 at{1.02, 2.05};  // on the segment from 0.95 to 1.05
  WayAhead w = wayAheadClear(g, path, at, 128);
  CHECK(w.on_path);
  CHECK(w.clear);
  CHECK(w.blocked_ahead_m == Approx(3.45 - 0.95));
  put(g, {2.55, 2.05}, 100);
  CHECK(wayAheadClear(g, path, at, 128).clear);
  put(g, {2.55, 2.05}, 128);  // "below" is strict
  w = wayAheadClear(g, path, at, 128);
  CHECK(w.on_path);
  CHECK_FALSE(w.clear);
  CHECK(w.blocked_ahead_m == Approx(2.55 - 0.95));
  CHECK(wayAheadClear(g, path, at, 129).clear);

  SECTION("behind the vehicle does not count") {
    OccupancyGrid b = field();
    put(b, {0.75, 2.05}, kLethalCost);
    CHECK(wayAheadClear(b, path, at, 128).clear);
  }
  SECTION("off the path: neither on it nor clear") {
    const WayAhead off = wayAheadClear(field(), path, {1.0, 2.25}, 128);
    CHECK_FALSE(off.on_path);
    CHECK_FALSE(off.clear);
    CHECK(off.blocked_ahead_m == 0.0);
    CHECK(wayAheadClear(field(), path, {1.0, 2.15}, 128).on_path);  // 0.1 m off
  }
  SECTION("an empty path, and a path leaving the map") {
    CHECK_FALSE(wayAheadClear(field(), {}, at, 128).clear);
    std::vector<Point2> out = path;
    out.push_back({4.05, 2.05});
    CHECK_FALSE(wayAheadClear(field(), out, at, 128).clear);
  }
}

TEST_CASE("pathCellsBelow: every stride-th point", "[clearance]") {
  OccupancyGrid g = field();
  const std::vector<Point2> path = straight(0.55, 1.45, 2.05);  // 10 points
  CHECK(pathCellsBelow(g, path, kInscribedCost, 2));
  put(g, path[3], kInscribedCost);
  CHECK(pathCellsBelow(g, path, kInscribedCost, 2));   // an odd point is skipped
  CHECK_FALSE(pathCellsBelow(g, path, kInscribedCost, 1));
  put(g, path[4], kInscribedCost);
  CHECK_FALSE(pathCellsBelow(g, path, kInscribedCost, 2));
  CHECK(pathCellsBelow(g, {}, kInscribedCost, 2));
  CHECK_FALSE(pathCellsBelow(g, {{-0.05, 2.05}}, kInscribedCost, 2));
}

TEST_CASE("escapeCell: the cheapest passable cell ahead within two cells, none when boxed in", "[clearance]") {
  // 11 x 11 cells of 0.1 m, all inside an obstacle's zone; the vehicle at cell (5, 5) heading +x
  // (columns grow with x; rows grow downwards, with -y).
  OccupancyGrid g(11, 11, 0.1, {0.0, 0.0}, kInscribedCost);
  const Cell here{5, 5};
  const Point2 c = g.cellCenter(here);
  const Pose2 pose{c.x, c.y, 0.0};
  CHECK_FALSE(escapeCell(g, here, pose));  // boxed in

  SECTION("ahead, not behind or off to the side") {
    g.setCost({3, 5}, kFreeCost);  // behind
    CHECK_FALSE(escapeCell(g, here, pose));
    g.setCost({6, 4}, kFreeCost);  // 45 degrees off the heading (more than 0.6 rad)
    CHECK_FALSE(escapeCell(g, here, pose));
    g.setCost({7, 4}, kFreeCost);  // 26.6 degrees
    const auto e = escapeCell(g, here, pose);
    REQUIRE(e);
    CHECK(*e == Cell{7, 4});
    // Turned round, the cell behind is the one ahead.
    const auto back = escapeCell(g, here, {c.x, c.y, std::numbers::pi});
    REQUIRE(back);
    CHECK(*back == Cell{3, 5});
  }
  SECTION("the cheapest wins, ties to the first row") {
    g.setCost({6, 5}, 100);
    g.setCost({7, 6}, 50);
    g.setCost({7, 4}, 50);
    const auto e = escapeCell(g, here, pose);
    REQUIRE(e);
    CHECK(*e == Cell{7, 4});
    g.setCost({7, 6}, 49);
    CHECK(*escapeCell(g, here, pose) == Cell{7, 6});
  }
  SECTION("within the radius only; unknown is not passable") {
    g.setCost({8, 5}, kFreeCost);  // three cells ahead
    CHECK_FALSE(escapeCell(g, here, pose));
    REQUIRE(escapeCell(g, here, pose, 3));
    CHECK(*escapeCell(g, here, pose, 3) == Cell{8, 5});
    g.setCost({7, 5}, kUnknownCost);
    CHECK_FALSE(escapeCell(g, here, pose));
  }
  SECTION("at the map border the cells beyond it are not candidates") {
    const Cell edge{0, 5};
    const Point2 e = g.cellCenter(edge);
    CHECK_FALSE(escapeCell(g, edge, {e.x, e.y, std::numbers::pi}));
    g.setCost({1, 5}, kFreeCost);
    CHECK_FALSE(escapeCell(g, edge, {e.x, e.y, std::numbers::pi}));
    CHECK(*escapeCell(g, edge, {e.x, e.y, 0.0}) == Cell{1, 5});
  }
}
