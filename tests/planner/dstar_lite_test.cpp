#include "agv/planner/dstar_lite.hpp"

#include <catch2/catch.hpp>

#include <algorithm>

#include "agv/planner/astar.hpp"
#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

namespace {

/// D* Lite's plan `p` against a fresh A*'s on `grid`: the same cost, a path of that cost, and
/// with the canonical path the very same cells.
void checkAgainstAStar(const OccupancyGrid& grid, const PlannerOptions& options, Cell start, Cell goal,
                       const PlanResult& p, const GridGraph& graph) {
  AStar fresh(grid, options);
  fresh.setGoal(goal);
  fresh.setStart(start);
  const PlanResult ref = fresh.plan();
  REQUIRE(p.cost == ref.cost);
  if (options.canonical_path) CHECK(p.path == ref.path);
  CHECK(pathCost(graph, p.path) == p.cost);
}

}  // namespace

TEST_CASE("D* Lite re-plans only the affected area", "[planner][dstarlite]") {
  OccupancyGrid grid(300, 300);
  DStarLite d(grid);
  d.setGoal({250, 150});
  d.setStart({20, 150});
  const PlanResult first = d.plan();
  REQUIRE(first.found());
  SECTION("an obstacle across the path") {
    for (int y = 140; y <= 160; ++y) {
      grid.setCost({100, y}, kLethalCost);
      d.updateCell({100, y}, kLethalCost);
    }
    const PlanResult again = d.plan();
    REQUIRE(again.found());
    CHECK(again.cost == referencePlan(grid, {20, 150}, {250, 150}).cost);
    // Re-planning costs less than searching the changed map from scratch in the same key order
    // (the paper's [k1; min(g, rhs)], which canonical_path keeps from the start).
    PlannerOptions paper_order;
    paper_order.canonical_path = true;
    DStarLite fresh(grid, paper_order);
    fresh.setGoal({250, 150});
    fresh.setStart({20, 150});
    const PlanResult scratch = fresh.plan();
    CHECK(scratch.cost == again.cost);
    CHECK(again.expansions < scratch.expansions);
  }
  SECTION("nothing changed: nothing to do") {
    const PlanResult again = d.plan();
    REQUIRE(again.found());
    CHECK(again.expansions == 0);
    CHECK(again.cost == first.cost);
  }
  SECTION("a change behind the goal, off every shortest path") {
    grid.setCost({290, 20}, kLethalCost);
    d.updateCell({290, 20}, kLethalCost);
    const PlanResult again = d.plan();
    CHECK(again.cost == first.cost);
    CHECK(again.expansions < 10);
  }
}

TEST_CASE("D* Lite keeps its state when the start moves (k_m)", "[planner][dstarlite]") {
  OccupancyGrid grid = randomGrid(120, 120, 0.2, 17, true);
  grid.setCost({5, 5}, kFreeCost);
  grid.setCost({110, 110}, kFreeCost);
  DStarLite d(grid);
  d.setGoal({110, 110});
  d.setStart({5, 5});
  PlanResult r = d.plan();
  REQUIRE(r.found());
  const std::uint64_t initial = r.expansions;
  std::uint64_t later = 0;
  SplitMix64 rng(3);
  // Walk along the path, dropping obstacles ahead now and then, as a vehicle would.
  for (int step = 0; step < 40 && r.path.size() > 12; ++step) {
    const Cell next = r.path[3];
    d.setStart(next);
    const Cell ahead = r.path[10];
    if (step % 3 == 0 && !(ahead == Cell{110, 110})) {
      grid.setCost(ahead, kLethalCost);
      d.updateCell(ahead, kLethalCost);
    }
    r = d.plan();
    const PlanResult ref = referencePlan(grid, next, {110, 110});
    REQUIRE(r.status == ref.status);
    if (!r.found()) break;
    CHECK(r.cost == ref.cost);
    later += r.expansions;
  }
  CHECK(later < initial * 10);
}

TEST_CASE("D* Lite state stays within 32 bytes per cell", "[planner][dstarlite]") {
  const OccupancyGrid grid = randomGrid(512, 512, 0.1, 8, false);
  DStarLite d(grid);
  d.setGoal({511, 511});
  d.setStart({0, 0});
  d.plan();
  const double per_cell = static_cast<double>(d.memoryBytes()) / static_cast<double>(grid.size());
  CHECK(per_cell <= 32.0);
}


TEST_CASE("D* Lite keeps no heap index per cell: a re-planned 512x512 planner holds under 21 bytes a cell",
          "[planner][dstarlite]") {
  // g and rhs (16 bytes), the graph's cost and moves (2), the marks' byte and three bits (for
  // the path, the cells changed since and the compaction's), the first
  // search's queue kept (at most 1) and the heap's entries: an index of 4 bytes a cell, as the
  // heap had before, would not fit.
  const OccupancyGrid grid = randomGrid(512, 512, 0.1, 8, false);
  for (const bool replanning : {false, true}) {
    PlannerOptions options;
    options.replanning = replanning;
    DStarLite d(grid, options);
    d.setGoal({511, 511});
    d.setStart({0, 0});
    REQUIRE(d.plan().found());
    d.setStart({1, 1});
    d.updateCell({40, 40}, kLethalCost);
    REQUIRE(d.plan().found());
    const double per_cell = static_cast<double>(d.memoryBytes()) / static_cast<double>(grid.size());
    INFO("replanning " << replanning << ": " << per_cell << " bytes a cell");
    CHECK(per_cell < 21.0);
  }
}

TEST_CASE("D* Lite resumes a search cut short by its budget", "[planner][dstarlite]") {
  OccupancyGrid grid(150, 150);
  DStarLite d(grid);
  d.setGoal({149, 0});
  d.setStart({0, 149});
  PlanBudget budget;
  budget.max_expansions = 20;
  std::uint64_t total = 0;
  PlanResult r;
  int calls = 0;
  do {
    r = d.plan(budget);
    total += r.expansions;
    ++calls;
  } while (r.status == PlanStatus::BudgetExhausted && calls < 100000);
  REQUIRE(r.found());
  CHECK(calls > 1);
  DStarLite fresh(grid);
  fresh.setGoal({149, 0});
  fresh.setStart({0, 149});
  const PlanResult once = fresh.plan();
  CHECK(r.cost == once.cost);
  CHECK(total == once.expansions);  // the pieces add up to the one search: nothing redone
}

TEST_CASE("D* Lite switches from A*-like ties to the paper's key order mid-search",
          "[planner][dstarlite]") {
  // The first search breaks ties towards the start; a cost change while it is cut short by its
  // budget re-keys the queue, and the resumed search must still be optimal.
  for (std::uint64_t seed = 1; seed <= 200; ++seed) {
    OccupancyGrid grid = randomGrid(40, 30, 0.25, seed, seed % 2 == 0);
    SplitMix64 rng(seed);
    const Cell start{rng.below(40), rng.below(30)}, goal{rng.below(40), rng.below(30)};
    DStarLite d(grid);
    d.setGoal(goal);
    d.setStart(start);
    PlanBudget budget;
    budget.max_expansions = static_cast<std::uint64_t>(1 + rng.below(200));
    d.plan(budget);
    for (int k = 0; k < 6; ++k) {
      const Cell c{rng.below(40), rng.below(30)};
      const std::uint8_t cost = rng.below(2) == 0 ? kLethalCost : kFreeCost;
      grid.setCost(c, cost);
      d.updateCell(c, cost);
    }
    const PlanResult r = d.plan();
    const PlanResult ref = referencePlan(grid, start, goal);
    INFO("seed " << seed);
    REQUIRE(r.status == ref.status);
    if (r.found()) {
      CHECK(r.cost == ref.cost);
      CHECK(pathCost(d.graph(), r.path) == r.cost);
    }
  }
}

TEST_CASE("D* Lite's first search, cut short by its budget, hands over when the start moves",
          "[planner][dstarlite]") {
  // The first search runs on a bucket queue keyed for the first start; a start move (and maybe a
  // cost change) before it ends hands its open states to the heap under the new keys, and the
  // resumed search must be optimal from the new start, in either tie order.
  for (std::uint64_t seed = 1; seed <= 200; ++seed) {
    OccupancyGrid grid = randomGrid(40, 30, 0.25, seed, seed % 3 == 0);
    SplitMix64 rng(seed * 7919);
    const Cell start{rng.below(40), rng.below(30)}, goal{rng.below(40), rng.below(30)};
    PlannerOptions options;
    options.canonical_path = seed % 2 == 0;
    DStarLite d(grid, options);
    d.setGoal(goal);
    d.setStart(start);
    PlanBudget budget;
    budget.max_expansions = static_cast<std::uint64_t>(1 + rng.below(150));
    d.plan(budget);
    const Cell moved{std::clamp(start.x + rng.below(5) - 2, 0, 39),
                     std::clamp(start.y + rng.below(5) - 2, 0, 29)};
    d.setStart(moved);
    if (seed % 4 == 1) {
      const Cell c{rng.below(40), rng.below(30)};
      grid.setCost(c, kLethalCost);
      d.updateCell(c, kLethalCost);
    }
    const PlanResult r = d.plan();
    const PlanResult ref = referencePlan(grid, moved, goal);
    INFO("seed " << seed);
    REQUIRE(r.status == ref.status);
    if (r.found()) {
      CHECK(r.cost == ref.cost);
      CHECK(pathCost(d.graph(), r.path) == r.cost);
    }
  }
}

TEST_CASE("D* Lite's re-plans along the way: the path kept where nothing next to it changed is the fresh descent",
          "[planner][dstarlite]") {
  // A vehicle drives its path in unknown terrain and learns the cells within a radius at every
  // step, as navigate does. Every re-plan's path, kept in part or descended afresh, must be the one
  // A* (canonical) finds from scratch on the same map with the same direction: the canonical path
  // is one path, whatever planner computes it.
  std::size_t replans = 0, checked = 0;
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const OccupancyGrid truth = randomGrid(60, 45, 0.2, seed, seed % 3 == 0);
    SplitMix64 rng(seed * 104729);
    OccupancyGrid known(truth.width(), truth.height());
    PlannerOptions options;
    options.canonical_path = true;
    DStarLite d(known, options);
    const Cell goal{rng.below(60), rng.below(45)};
    Cell at{rng.below(60), rng.below(45)};
    if (truth.cost(goal) == kLethalCost || truth.cost(at) == kLethalCost) continue;
    d.setGoal(goal);
    int direction = -1;
    // Half the drives tell the planner cell by cell, half in one batch a step as navigate and a
    // vehicle do (a batch of rises only recomputes the neighbours whose rhs came through it).
    const bool batched = seed % 2 == 1;
    std::vector<CellChange> seen;
    for (int step = 0; step < 400 && !(at == goal); ++step) {
      const int r = 4;
      seen.clear();
      for (int dy = -r; dy <= r; ++dy) {
        for (int dx = -r; dx <= r; ++dx) {
          const Cell c{at.x + dx, at.y + dy};
          if (dx * dx + dy * dy > r * r || !truth.inBounds(c) || known.cost(c) == truth.cost(c)) continue;
          known.setCost(c, truth.cost(c));
          if (batched) {
            seen.push_back({c, truth.cost(c)});
          } else {
            d.updateCell(c, truth.cost(c));
          }
        }
      }
      if (batched) d.updateCells(seen);
      d.setStart(at);
      const PlanResult p = d.plan({}, direction);
      ++replans;
      AStar fresh(known, options);
      fresh.setGoal(goal);
      fresh.setStart(at);
      const PlanResult ref = fresh.plan({}, direction);
      INFO("seed " << seed << " step " << step);
      REQUIRE(p.status == ref.status);
      if (!p.found()) break;
      CHECK(p.path == ref.path);
      CHECK(pathCost(d.graph(), p.path) == p.cost);
      ++checked;
      direction = directionOf(p.path[0], p.path[1]);
      at = p.path[1];
    }
  }
  CHECK(checked > 500);
  WARN(replans << " re-plans checked");
}

TEST_CASE("D* Lite keeps one entry a state when it compacts: a cell flickering beside a still vehicle leaves the heap bounded",
          "[planner][dstarlite]") {
  // The cell beside the start is shut and opened 12 000 times, the vehicle standing. States just
  // off the search's reach see their cost-to-goal rise and fall back each time: every fall
  // pushes an entry and every rise keeps the older ones as lower bounds, all live. Without one
  // entry a state at the compaction they grow with the changes (12 058 here); with it, the heap
  // stays at its compaction size.
  OccupancyGrid grid(60, 60);
  PlannerOptions options;
  options.canonical_path = true;
  options.replanning = true;
  DStarLite d(grid, options);
  const Cell start{30, 30}, goal{55, 30}, flicker{31, 31};
  d.setGoal(goal);
  d.setStart(start);
  REQUIRE(d.plan().found());
  std::size_t most = 0;
  for (int i = 0; i < 12000; ++i) {
    const std::uint8_t cost = i % 2 == 0 ? kLethalCost : kFreeCost;
    grid.setCost(flicker, cost);
    d.updateCell(flicker, cost);
    const PlanResult p = d.plan();
    REQUIRE(p.found());
    most = std::max(most, d.openEntries());
    if (i % 500 < 2) {
      INFO("change " << i);
      checkAgainstAStar(grid, options, start, goal, p, d.graph());
    }
  }
  INFO("at most " << most << " heap entries");
  CHECK(most <= 5000);
}

TEST_CASE("D* Lite drops its heap's dead entries: a door shut and opened again and again leaves the heap bounded",
          "[planner][dstarlite]") {
  // A wall with two doors; the near one is shut and opened 3000 times, the vehicle re-planning
  // each time and stepping back and forth (k_m grows, stored keys go stale). Every change leaves
  // entries behind that no search takes out (their states changed since); a search rebuilds the
  // heap with its live ones once it has doubled. Every tenth plan is checked against A*; both tie
  // orders (the first cost change switches the A*-like one to the paper's).
  // A third run keeps the vehicle still: k_m stays, and the states beyond the door see their
  // cost-to-goal fall and rise again and again, leaving entries that stay lower bounds.
  for (const auto& [canonical, still] : {std::pair{true, false}, std::pair{false, false}, std::pair{true, true}}) {
    OccupancyGrid grid(90, 90);
    for (int y = 0; y < 90; ++y) grid.setCost({45, y}, kLethalCost);
    const Cell near_door{45, 40}, far_door{45, 75}, goal{85, 40};
    grid.setCost(near_door, kFreeCost);
    grid.setCost(far_door, kFreeCost);
    PlannerOptions options;
    options.canonical_path = canonical;
    DStarLite d(grid, options);
    d.setGoal(goal);
    d.setStart({5, 40});
    REQUIRE(d.plan().found());
    std::size_t most = 0;
    for (int i = 0; i < 3000; ++i) {
      const std::uint8_t cost = i % 2 == 0 ? kLethalCost : kFreeCost;
      const Cell start{still ? 5 : 5 + (i / 2) % 3, 40};
      grid.setCost(near_door, cost);
      d.setStart(start);
      d.updateCell(near_door, cost);
      const PlanResult p = d.plan();
      REQUIRE(p.found());
      most = std::max(most, d.openEntries());
      if (i % 10 < 2) {
        INFO("canonical " << canonical << ", still " << still << ", change " << i);
        checkAgainstAStar(grid, options, start, goal, p, d.graph());
      }
    }
    INFO("canonical " << canonical << ", still " << still << ": at most " << most << " heap entries");
    CHECK(most <= 5000);  // 4096 and what one change and its search push
  }
}

TEST_CASE("D* Lite re-plans right after its start went off the map and came back elsewhere",
          "[planner][dstarlite]") {
  // A vehicle's pose can leave the map for a moment (localization at the edge): the planner is
  // told of a start outside it, then of one inside again, far from the last. The move counts
  // from the last start on the map (k_m, the keys' epoch): every path is A*'s from scratch.
  std::size_t checked = 0;
  for (std::uint64_t seed = 1; seed <= 60; ++seed) {
    const OccupancyGrid truth = randomGrid(50, 40, 0.2, seed, false);
    SplitMix64 rng(seed * 7919);
    OccupancyGrid known(truth.width(), truth.height());
    PlannerOptions options;
    options.canonical_path = true;
    DStarLite d(known, options);
    const Cell goal{rng.below(50), rng.below(40)};
    if (truth.cost(goal) == kLethalCost) continue;
    d.setGoal(goal);
    Cell at{rng.below(50), rng.below(40)};
    for (int round = 0; round < 12; ++round) {
      if (truth.cost(at) != kLethalCost) {
        d.setStart(at);
        (void)d.plan();
      }
      // Learn a patch of the map, leave it, come back somewhere else.
      std::vector<CellChange> seen;
      const Cell c{rng.below(50), rng.below(40)};
      for (int dy = -3; dy <= 3; ++dy) {
        for (int dx = -3; dx <= 3; ++dx) {
          const Cell q{c.x + dx, c.y + dy};
          if (!truth.inBounds(q) || known.cost(q) == truth.cost(q)) continue;
          known.setCost(q, truth.cost(q));
          seen.push_back({q, truth.cost(q)});
        }
      }
      d.updateCells(seen);
      d.setStart({-1 - rng.below(5), rng.below(40)});
      at = {rng.below(50), rng.below(40)};
      if (known.cost(at) == kLethalCost) continue;
      d.setStart(at);
      const PlanResult p = d.plan();
      AStar fresh(known, options);
      fresh.setGoal(goal);
      fresh.setStart(at);
      const PlanResult ref = fresh.plan();
      INFO("seed " << seed << " round " << round);
      REQUIRE(p.status == ref.status);
      if (!p.found()) continue;
      CHECK(p.cost == ref.cost);
      CHECK(p.path == ref.path);
      ++checked;
    }
  }
  CHECK(checked > 300);
}
