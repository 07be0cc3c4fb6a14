#include "agv/planner/path_join.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "agv/planner/clearance.hpp"
#include "agv/planner/path_follower.hpp"

using namespace agv::planner;

namespace {

/// 10 m x 10 m of 0.1 m cells, free.
OccupancyGrid field() { return OccupancyGrid(100, 100, 0.1, {0.0, 0.0}); }

/// A straight path from `from` at `heading`, `length_m` long, a point every 0.05 m.
std::vector<Point2> ray(Point2 from, double heading, double length_m) {
  std::vector<Point2> p;
  for (int i = 0; i * 0.05 <= length_m + 1e-9; ++i) {
    p.push_back({from.x + i * 0.05 * std::cos(heading), from.y + i * 0.05 * std::sin(heading)});
  }
  return p;
}

double headingOf(const std::vector<Point2>& p, std::size_t i) {
  return std::atan2(p[i + 1].y - p[i].y, p[i + 1].x - p[i].x);
}

}  // namespace

TEST_CASE("pathFromPose: from the vehicle to the goal, corners within its own cell dropped", "[path_join]") {
  const Pose2 at{0.5, 0.5, 0.0};
  const Point2 goal{1.7, 0.5};
  // Cell centres of 0.3 m cells: the start cell, four more, the goal cell.
  const std::vector<Point2> grid{{0.45, 0.45}, {0.75, 0.45}, {1.05, 0.45}, {1.35, 0.45}, {1.65, 0.45}};
  const auto p = pathFromPose(at, grid, goal, 0.3 * 1.2);
  REQUIRE(p.size() >= 2);
  CHECK(p.front() == Point2{0.5, 0.5});
  CHECK(p.back() == goal);
  // The first corner kept is (1.05, 0.45): the path leaves towards it, not towards (0.75, 0.45).
  CHECK(headingOf(p, 0) == Approx(std::atan2(-0.05, 0.55)).margin(0.01));
  const auto kinked = pathFromPose(at, grid, goal, 0.0);
  CHECK(headingOf(kinked, 0) == Approx(std::atan2(-0.05, 0.25)).margin(0.01));
  for (std::size_t i = 1; i < p.size(); ++i) {
    CHECK(std::hypot(p[i].x - p[i - 1].x, p[i].y - p[i - 1].y) <= 0.05 + 1e-6);
  }

  SECTION("an empty grid path or the start cell alone: straight to the goal") {
    for (const auto& g : {std::vector<Point2>{}, std::vector<Point2>{{0.45, 0.45}}}) {
      const auto s = pathFromPose(at, g, goal, 0.36);
      REQUIRE(s.size() >= 2);
      CHECK(s.front() == Point2{0.5, 0.5});
      CHECK(s.back() == goal);
      CHECK(headingOf(s, 0) == Approx(0.0).margin(1e-9));
    }
  }
}

TEST_CASE("joinPath: the new path as it is when slow, aligned or too short", "[path_join]") {
  const OccupancyGrid g = field();
  const Pose2 at{2.0, 5.0, 0.0};
  const auto turned = ray({2.0, 5.0}, 0.3, 3.0);
  JoinResult r = joinPath(at, 0.1, turned, g);  // "at or below 0.1 m/s"
  CHECK(r.kind == JoinKind::Direct);
  CHECK(r.path == turned);
  const auto aligned = ray({2.0, 5.0}, 0.07, 3.0);  // within 0.08 rad
  r = joinPath(at, 0.8, aligned, g);
  CHECK(r.kind == JoinKind::Direct);
  CHECK(r.path == aligned);
  CHECK(joinPath(at, 0.8, ray({2.0, 5.0}, 0.09, 3.0), g).kind == JoinKind::Blended);
  r = joinPath(at, 0.8, {}, g);
  CHECK(r.kind == JoinKind::Direct);
  CHECK(r.path.empty());
  CHECK(joinPath(at, 0.8, {{2.0, 5.0}}, g).kind == JoinKind::Direct);
}

TEST_CASE("joinPath: a curve from the heading that joins the new path and keeps its rest", "[path_join]") {
  const OccupancyGrid g = field();
  const Pose2 at{2.0, 5.0, 0.0};
  const auto path = ray({2.0, 5.0}, 0.3, 3.0);
  const JoinResult r = joinPath(at, 0.5, path, g);
  REQUIRE(r.kind == JoinKind::Blended);
  CHECK(r.merge_m == 0.5);  // the first merge whose curve is drivable at 0.5 m/s
  REQUIRE(r.path.size() > 3);
  CHECK(r.path.front() == Point2{2.0, 5.0});
  CHECK(headingOf(r.path, 0) == Approx(0.0).margin(0.05));  // leaves along its heading
  CHECK(r.path.back() == path.back());
  // From the joining point on it is the new path, point for point.
  const Point2 join{2.0 + 0.5 * std::cos(0.3), 5.0 + 0.5 * std::sin(0.3)};
  std::size_t j = 0;
  while (j < r.path.size() && std::hypot(r.path[j].x - join.x, r.path[j].y - join.y) > 1e-9) ++j;
  REQUIRE(j < r.path.size());
  const std::size_t tail = r.path.size() - j - 1;
  for (std::size_t i = 0; i < tail; ++i) CHECK(r.path[r.path.size() - 1 - i] == path[path.size() - 1 - i]);
  CHECK(tail == path.size() - 11);  // the new path's points beyond 0.5 m (index 10 is on the joint)
  CHECK(maxCurvature(r.path, 0.5) <= std::min(1.2 / 0.5, 2.0 * 0.6 / 0.25));

  SECTION("faster, the curvature limit 2 a / v^2 rules out every merge") {
    const JoinResult fast = joinPath(at, 1.5, path, g);
    CHECK(fast.kind == JoinKind::None);
    CHECK(fast.path.empty());
    JoinOptions gentle;
    gentle.max_lateral_accel_m_s2 = 6.0;
    gentle.max_yaw_rate_rad_s = 12.0;
    CHECK(joinPath(at, 1.5, path, g, gentle).kind == JoinKind::Blended);
  }
}

TEST_CASE("joinPath: none when the new path turns back or the curve meets an obstacle", "[path_join]") {
  OccupancyGrid g = field();
  const Pose2 at{2.0, 5.0, 0.0};
  CHECK(joinPath(at, 0.5, ray({2.0, 5.0}, 3.0, 3.0), g).kind == JoinKind::None);  // turns back
  const auto path = ray({2.0, 5.0}, 0.3, 3.0);
  // An inscribed cell on the 0.5 m curve near its joint (a point that is checked, every other
  // one is): the next merge, 0.8 m, passes beside it.
  const auto curve = blendInto(at, path, 0.5, 0.05);
  REQUIRE(curve.size() > 10);
  g.setCost(*g.worldToCell(curve[10]), kInscribedCost);
  const JoinResult r = joinPath(at, 0.5, path, g);
  REQUIRE(r.kind == JoinKind::Blended);
  CHECK(r.merge_m == 0.8);
  CHECK(pathCellsBelow(g, r.path, kInscribedCost, 2));
  // The vehicle's own cell inscribed: no curve is clear.
  g.setCost(*g.worldToCell({2.0, 5.0}), kInscribedCost);
  CHECK(joinPath(at, 0.5, path, g).kind == JoinKind::None);

  SECTION("a curve leaving the map is not clear") {
    const Pose2 edge{2.0, 0.12, 0.0};
    const JoinResult out = joinPath(edge, 0.5, ray({2.0, 0.12}, -0.3, 3.0), field());
    CHECK(out.kind == JoinKind::None);
    CHECK(out.path.empty());
  }
}
