#include "agv/planner/occupancy_grid.hpp"

#include <catch2/catch.hpp>

using namespace agv::planner;

TEST_CASE("grid stores one cost byte per cell, row-major", "[planner][grid]") {
  OccupancyGrid g(4, 3, 0.30, {}, kUnknownCost);
  CHECK(g.size() == 12);
  CHECK(g.cost({3, 2}) == kUnknownCost);
  g.setCost({1, 2}, 77);
  CHECK(g.costs()[g.index({1, 2})] == 77);
  CHECK(g.index({1, 2}) == 9);
  CHECK(g.cellAt(9) == Cell{1, 2});
  CHECK(g.inBounds({0, 0}));
  CHECK_FALSE(g.inBounds({4, 0}));
  CHECK_FALSE(g.inBounds({0, -1}));
}

TEST_CASE("world and cell coordinates convert both ways", "[planner][grid]") {
  // 10 x 5 cells of 0.3 m, origin (lower-left corner of the last row) at (-1, 2).
  OccupancyGrid g(10, 5, 0.30, {-1.0, 2.0});
  SECTION("cell centres") {
    const Point2 p = g.cellCenter({0, 4});  // last row, first column: the lower-left cell
    CHECK(p.x == Approx(-0.85));
    CHECK(p.y == Approx(2.15));
    const Point2 top = g.cellCenter({9, 0});
    CHECK(top.x == Approx(-1.0 + 9.5 * 0.3));
    CHECK(top.y == Approx(2.0 + 4.5 * 0.3));
  }
  SECTION("round trip for every cell") {
    for (int y = 0; y < g.height(); ++y) {
      for (int x = 0; x < g.width(); ++x) {
        const auto c = g.worldToCell(g.cellCenter({x, y}));
        REQUIRE(c.has_value());
        CHECK(*c == Cell{x, y});
      }
    }
  }
  SECTION("outside the grid") {
    CHECK_FALSE(g.worldToCell({-1.01, 2.1}).has_value());
    CHECK_FALSE(g.worldToCell({0.0, 3.51}).has_value());
    CHECK(g.worldToCellClamped({-50.0, -50.0}) == Cell{0, 4});
    CHECK(g.worldToCellClamped({50.0, 50.0}) == Cell{9, 0});
  }
}

TEST_CASE("cell boxes grow, clip and include", "[planner][grid]") {
  CellBox b;
  CHECK(b.empty());
  b.include({3, 4});
  b.include({1, 6});
  CHECK(b.x0 == 1);
  CHECK(b.y0 == 4);
  CHECK(b.x1 == 4);
  CHECK(b.y1 == 7);
  CHECK(b.area() == 9);
  const CellBox c = b.grown(2).clipped(5, 8);
  CHECK(c.x0 == 0);
  CHECK(c.y0 == 2);
  CHECK(c.x1 == 5);
  CHECK(c.y1 == 8);
}
