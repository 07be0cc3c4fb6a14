#include "agv/planner/dstar.hpp"

#include <catch2/catch.hpp>

#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

TEST_CASE("D* searches backwards from the goal and stops when the start is CLOSED",
          "[planner][dstar]") {
  DStar d(OccupancyGrid(60, 60));
  d.setGoal({30, 30});
  d.setStart({35, 30});
  CHECK(d.tag({30, 30}) == DStar::Tag::New);
  const PlanResult r = d.plan();
  REQUIRE(r.found());
  CHECK(r.costCells() == Approx(5.0));
  CHECK(d.tag({30, 30}) == DStar::Tag::Closed);
  CHECK(d.tag({35, 30}) == DStar::Tag::Closed);
  // No heuristic: it grew a disc around the goal, and far cells were never reached.
  CHECK(d.tag({25, 30}) != DStar::Tag::New);
  CHECK(d.tag({0, 0}) == DStar::Tag::New);
}

TEST_CASE("D* follows back pointers from the start (the paper's robot)", "[planner][dstar]") {
  const OccupancyGrid grid = gridFromAscii({
      ".....",
      ".###.",
      ".#...",
      ".#.#.",
      "...#.",
  });
  DStar d(grid);
  d.setGoal({2, 2});
  d.setStart({4, 4});
  const PlanResult r = d.plan();
  REQUIRE(r.found());
  CHECK(r.path.front() == Cell{4, 4});
  CHECK(r.path.back() == Cell{2, 2});
  CHECK(pathCost(d.graph(), r.path) == r.cost);
  CHECK(r.cost == referencePlan(grid, {4, 4}, {2, 2}).cost);
}

TEST_CASE("D* re-computes only the affected area after a change", "[planner][dstar]") {
  OccupancyGrid grid(200, 200);
  DStar d(grid);
  d.setGoal({100, 100});
  d.setStart({180, 100});
  const PlanResult first = d.plan();
  REQUIRE(first.found());
  SECTION("an obstacle on the path: a RAISE wave, then LOWER, local") {
    for (int y = 97; y <= 103; ++y) {
      grid.setCost({150, y}, kLethalCost);
      d.updateCell({150, y}, kLethalCost);
    }
    const PlanResult again = d.plan();
    REQUIRE(again.found());
    CHECK(again.cost == referencePlan(grid, {180, 100}, {100, 100}).cost);
    CHECK(again.cost > first.cost);
    CHECK(again.expansions > 0);
    CHECK(again.expansions * 4 < first.expansions);
  }
  SECTION("a change far from the path costs next to nothing") {
    grid.setCost({101, 5}, kLethalCost);
    d.updateCell({101, 5}, kLethalCost);
    const PlanResult again = d.plan();
    REQUIRE(again.found());
    CHECK(again.cost == first.cost);
    CHECK(again.expansions < 50);
  }
}

TEST_CASE("D* lowers costs when an obstacle disappears", "[planner][dstar]") {
  OccupancyGrid grid = gridFromAscii({
      "..........",
      "..........",
      "#########.",
      "..........",
  });
  DStar d(grid);
  d.setGoal({0, 3});
  d.setStart({0, 0});
  const PlanResult walled = d.plan();
  REQUIRE(walled.found());
  CHECK(walled.cost == referencePlan(grid, {0, 0}, {0, 3}).cost);
  grid.setCost({0, 2}, kFreeCost);
  d.updateCell({0, 2}, kFreeCost);
  const PlanResult open = d.plan();
  REQUIRE(open.found());
  CHECK(open.costCells() == Approx(3.0));
}
