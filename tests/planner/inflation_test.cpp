#include "agv/planner/inflation.hpp"

#include <catch2/catch.hpp>
#include <cmath>

#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

TEST_CASE("inflation cost decays with distance beyond the inscribed radius", "[planner][inflation]") {
  InflationOptions o;
  o.inscribed_radius_m = 0.3;
  o.inflation_radius_m = 1.5;
  o.cost_scaling_factor = 2.0;
  const Inflator inf(o, 0.3);
  CHECK(inf.costAtDistance(0.0) == kLethalCost);
  CHECK(inf.costAtDistance(0.3) == kInscribedCost);
  CHECK(inf.costAtDistance(0.6) == std::lround(252 * std::exp(-2.0 * 0.3)));
  CHECK(inf.costAtDistance(0.6) > inf.costAtDistance(0.9));
  CHECK(inf.costAtDistance(0.9) > inf.costAtDistance(1.2));
  CHECK(inf.costAtDistance(1.6) == kFreeCost);
  CHECK(inf.radiusCells() == 5);
}

TEST_CASE("inflating a grid: Euclidean distances to the nearest lethal cell", "[planner][inflation]") {
  OccupancyGrid base(21, 21);
  base.setCost({10, 10}, kLethalCost);
  base.setCost({0, 0}, kUnknownCost);
  base.setCost({10, 12}, 40);
  InflationOptions o;
  o.inscribed_radius_m = 0.3;
  o.inflation_radius_m = 1.8;
  const Inflator inf(o, 0.3);
  const OccupancyGrid out = inf.inflate(base);
  CHECK(out.cost({10, 10}) == kLethalCost);
  CHECK(out.cost({11, 10}) == kInscribedCost);             // 0.3 m
  CHECK(out.cost({12, 11}) == inf.costAtDistance(0.3 * std::sqrt(5.0)));
  CHECK(out.cost({13, 14}) == inf.costAtDistance(1.5));    // 3-4-5 triangle
  CHECK(out.cost({10, 12}) == std::max<std::uint8_t>(40, inf.costAtDistance(0.6)));  // own cost kept if higher
  CHECK(out.cost({0, 0}) == kUnknownCost);                 // unknown stays unknown far away
  CHECK(out.cost({20, 20}) == kFreeCost);
  for (int x = 10; x < 16; ++x) CHECK(out.cost({x, 10}) >= out.cost({x + 1, 10}));  // darker nearer
}

TEST_CASE("a regional update equals a full re-inflation and touches only the region",
          "[planner][inflation]") {
  OccupancyGrid base = randomGrid(120, 90, 0.03, 21, false);
  const Inflator inf(InflationOptions{}, 0.3);
  OccupancyGrid inflated = inf.inflate(base);
  SplitMix64 rng(5);
  for (int round = 0; round < 60; ++round) {
    CellBox changed;
    const Cell c{rng.below(120), rng.below(90)};
    for (int k = 0; k < 1 + rng.below(5); ++k) {
      const Cell at{std::min(119, c.x + rng.below(3)), std::min(89, c.y + rng.below(3))};
      base.setCost(at, rng.below(2) == 0 ? kLethalCost : kFreeCost);
      changed.include(at);
    }
    const OccupancyGrid before = inflated;
    const auto changes = inf.update(base, changed, inflated);
    const OccupancyGrid full = inf.inflate(base);
    REQUIRE(inflated == full);
    // The reported changes are exactly the cells that differ.
    std::size_t differing = 0;
    for (std::size_t i = 0; i < full.size(); ++i) differing += before.costs()[i] != full.costs()[i] ? 1 : 0;
    CHECK(changes.size() == differing);
    for (const CellChange& ch : changes) CHECK(before.cost(ch.cell) != ch.cost);
    // Work stays local: a few cells changed -> at most (changed + 2r)^2 cells written.
    inf.update(base, changed, inflated);
    const auto side = static_cast<std::size_t>(3 + 2 * inf.radiusCells());
    CHECK(inf.lastCellsWritten() <= side * side);
    CHECK(inf.lastCellsRead() <= (side + 2 * static_cast<std::size_t>(inf.radiusCells())) *
                                     (side + 2 * static_cast<std::size_t>(inf.radiusCells())));
    CHECK(inf.lastCellsRead() < base.size() / 4);
  }
}
