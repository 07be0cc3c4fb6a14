#include "agv/planner/astar.hpp"

#include <catch2/catch.hpp>

#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

TEST_CASE("A* searches from scratch every call, reusing its arrays", "[planner][astar]") {
  const OccupancyGrid grid = randomGrid(50, 50, 0.25, 3, true);
  AStar a(grid);
  a.setGoal({49, 49});
  a.setStart({0, 0});
  const PlanResult first = a.plan();
  const PlanResult second = a.plan();
  CHECK(first.status == second.status);
  CHECK(first.cost == second.cost);
  CHECK(first.expansions == second.expansions);  // nothing is carried over
}

TEST_CASE("A* expands no more with the deeper-first tie-break than with the canonical one",
          "[planner][astar]") {
  PlannerOptions canonical;
  canonical.canonical_path = true;
  AStar fast(OccupancyGrid(100, 100));
  AStar settled(OccupancyGrid(100, 100), canonical);
  for (AStar* a : {&fast, &settled}) {
    a->setGoal({90, 60});
    a->setStart({3, 7});
  }
  const PlanResult f = fast.plan();
  const PlanResult s = settled.plan();
  REQUIRE(f.found());
  REQUIRE(s.found());
  CHECK(f.cost == s.cost);
  CHECK(f.expansions <= s.expansions);
  // On open ground the deeper-first search expands little more than the path itself.
  CHECK(f.expansions < 3 * f.path.size());
}

TEST_CASE("A* handles graded costs and prefers cheap detours", "[planner][astar]") {
  // A band of cost 225 (digit 9) across the map, with a free gap at the bottom.
  const OccupancyGrid grid = gridFromAscii({
      "....9....",
      "....9....",
      "....9....",
      "....9....",
      ".........",
  });
  PlannerOptions o;
  o.cost.cost_weight = 10.0;
  AStar a(grid, o);
  a.setGoal({8, 0});
  a.setStart({0, 0});
  const PlanResult r = a.plan();
  REQUIRE(r.found());
  CHECK(std::find(r.path.begin(), r.path.end(), Cell{4, 4}) != r.path.end());
  o.cost.cost_weight = 0.0;
  AStar plain(grid, o);
  plain.setGoal({8, 0});
  plain.setStart({0, 0});
  CHECK(plain.plan().costCells() == Approx(8.0));
}
