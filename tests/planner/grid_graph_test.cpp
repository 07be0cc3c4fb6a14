#include "agv/planner/grid_graph.hpp"

#include <catch2/catch.hpp>
#include <cmath>

#include "test_grids.hpp"

using namespace agv::planner;
using agv::planner::test::gridFromAscii;

namespace {
constexpr int kE = 0, kNE = 1, kN = 2, kW = 4, kSE = 7;
}

TEST_CASE("straight and diagonal moves cost 1 and sqrt(2) cells", "[planner][graph]") {
  const GridGraph g(OccupancyGrid(5, 5), CostOptions{0.0, true});
  const auto n = g.node({2, 2});
  CHECK(g.arcCost(n, kE) == kCostScale);
  CHECK(costInCells(g.arcCost(n, kNE)) == Approx(std::sqrt(2.0)).epsilon(1e-5));
  CHECK(g.cell(g.neighbour(n, kN)) == Cell{2, 1});
  CHECK(g.cell(g.neighbour(n, kSE)) == Cell{3, 3});
}

TEST_CASE("moves into costly cells are scaled by 1 + weight * cost / 252", "[planner][graph]") {
  OccupancyGrid grid(3, 1);
  grid.setCost({1, 0}, 126);
  grid.setCost({2, 0}, kMaxGradedCost);
  const GridGraph g(grid, CostOptions{2.0, true});
  CHECK(costInCells(g.arcCost(g.node({0, 0}), kE)) == Approx(2.0));  // 1 * (1 + 2 * 0.5)
  CHECK(costInCells(g.arcCost(g.node({1, 0}), kE)) == Approx(3.0));  // 1 * (1 + 2 * 1)
  CHECK(costInCells(g.arcCost(g.node({1, 0}), kW)) == Approx(1.0));  // entering a free cell
  const GridGraph plain(grid, CostOptions{0.0, true});
  CHECK(plain.arcCost(plain.node({0, 0}), kE) == kCostScale);
}

TEST_CASE("a diagonal may not cut a corner", "[planner][graph]") {
  const GridGraph g(gridFromAscii({"..", "#."}), CostOptions{});
  // From (0,0) south-east to (1,1): the cell below (0,1) is blocked.
  CHECK(g.arcCost(g.node({0, 0}), kSE) == kInfiniteCost);
  CHECK(g.arcCost(g.node({0, 0}), kE) != kInfiniteCost);
}

TEST_CASE("blocked, inscribed and out-of-map cells are not passable", "[planner][graph]") {
  OccupancyGrid grid(3, 1);
  grid.setCost({1, 0}, kInscribedCost);
  const GridGraph g(grid, CostOptions{});
  CHECK_FALSE(g.passable(Cell{1, 0}));
  CHECK_FALSE(g.passable(Cell{-1, 0}));
  CHECK_FALSE(g.passable(Cell{3, 0}));
  CHECK(g.arcCost(g.node({0, 0}), kE) == kInfiniteCost);
  CHECK(g.arcCost(g.node({0, 0}), kW) == kInfiniteCost);  // the padding beyond the border
}

TEST_CASE("unknown cells are free or blocked by option", "[planner][graph]") {
  const OccupancyGrid grid = gridFromAscii({".?."});
  const GridGraph optimistic(grid, CostOptions{1.0, true});
  const GridGraph cautious(grid, CostOptions{1.0, false});
  CHECK(optimistic.arcCost(optimistic.node({0, 0}), kE) == kCostScale);
  CHECK(cautious.arcCost(cautious.node({0, 0}), kE) == kInfiniteCost);
}

TEST_CASE("the octile heuristic never exceeds a move's cost (consistency)", "[planner][graph]") {
  const GridGraph g(agv::planner::test::randomGrid(12, 9, 0.2, 4, true), CostOptions{3.0, true});
  for (int y = 0; y < 9; ++y) {
    for (int x = 0; x < 12; ++x) {
      const auto u = g.node({x, y});
      for (int d = 0; d < 8; ++d) {
        const Cost arc = g.arcCost(u, d);
        if (arc != kInfiniteCost) CHECK(g.heuristic(u, g.neighbour(u, d)) <= arc);
      }
    }
  }
  CHECK(costInCells(g.heuristic(g.node({0, 0}), g.node({4, 1}))) == Approx(3 + std::sqrt(2.0)).epsilon(1e-5));
}

TEST_CASE("setCost reports whether the cost changed", "[planner][graph]") {
  GridGraph g(OccupancyGrid(2, 2), CostOptions{});
  CHECK(g.setCost({1, 1}, kLethalCost));
  CHECK_FALSE(g.setCost({1, 1}, kLethalCost));
  CHECK(g.cost(Cell{1, 1}) == kLethalCost);
}
