#pragma once

// Helpers shared by the planner tests: grids from ASCII art, random grids and a fresh A*
// reference.

#include <string>
#include <vector>

#include "agv/planner/astar.hpp"
#include "agv/planner/map_generator.hpp"
#include "agv/planner/occupancy_grid.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner::test {

/// '.' free, '#' lethal, '?' unknown, digits 1..9 graded cost digit*25.
inline OccupancyGrid gridFromAscii(const std::vector<std::string>& rows) {
  OccupancyGrid g(static_cast<int>(rows.front().size()), static_cast<int>(rows.size()));
  for (int y = 0; y < g.height(); ++y) {
    for (int x = 0; x < g.width(); ++x) {
      const char c = rows[static_cast<std::size_t>(y)][static_cast<std::size_t>(x)];
      std::uint8_t cost = kFreeCost;
      if (c == '#') cost = kLethalCost;
      if (c == '?') cost = kUnknownCost;
      if (c >= '1' && c <= '9') cost = static_cast<std::uint8_t>((c - '0') * 25);
      g.setCost({x, y}, cost);
    }
  }
  return g;
}

inline OccupancyGrid randomGrid(int w, int h, double density, std::uint64_t seed, bool graded) {
  SplitMix64 rng(seed);
  OccupancyGrid g(w, h);
  for (auto& c : g.costs()) {
    const double u = rng.uniform();
    if (u < density) {
      c = kLethalCost;
    } else if (graded && u < density + 0.2) {
      c = static_cast<std::uint8_t>(1 + rng.below(kMaxGradedCost));
    } else {
      c = kFreeCost;
    }
  }
  return g;
}

/// Optimal cost from scratch on `grid` (the reference), kInfiniteCost if unreachable.
inline PlanResult referencePlan(const OccupancyGrid& grid, Cell start, Cell goal,
                                const CostOptions& cost = {}) {
  PlannerOptions o;
  o.cost = cost;
  AStar a(grid, o);
  a.setGoal(goal);
  a.setStart(start);
  return a.plan();
}

inline const std::vector<Algorithm>& allAlgorithms() {
  static const std::vector<Algorithm> all{Algorithm::AStar, Algorithm::DStar, Algorithm::DStarLite};
  return all;
}

}  // namespace agv::planner::test
