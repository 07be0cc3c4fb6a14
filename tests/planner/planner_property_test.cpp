// Randomized property tests: over thousands of seeded grids and edit sequences (cells blocked and
// freed on and off the current path, graded costs raised and lowered, the start moved, the goal
// changed), D* and D* Lite must give the same status and cost as A* from scratch after every edit,
// and every path must be valid: connected, no corner cut, no blocked cell, of the reported cost.
#include <catch2/catch.hpp>

#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

namespace {

struct World {
  OccupancyGrid grid;
  CostOptions cost;
  Cell start, goal;
};

Cell randomCell(const OccupancyGrid& g, SplitMix64& rng) {
  return {rng.below(g.width()), rng.below(g.height())};
}

std::uint8_t randomCost(SplitMix64& rng) {
  switch (rng.below(5)) {
    case 0: return kFreeCost;
    case 1: return kLethalCost;
    case 2: return kUnknownCost;
    case 3: return kInscribedCost;
    default: return static_cast<std::uint8_t>(1 + rng.below(kMaxGradedCost));
  }
}

/// What the reference said, over the whole run: the property means little unless both answers
/// (a path, none) occur often and the paths are not trivial.
struct Coverage {
  std::uint64_t found = 0, no_path = 0, long_paths = 0;
};

void checkAgainstReference(const World& w, std::vector<std::unique_ptr<Planner>>& planners,
                           std::uint64_t seed, int edit, Coverage& coverage) {
  const PlanResult ref = referencePlan(w.grid, w.start, w.goal, w.cost);
  if (ref.found()) {
    ++coverage.found;
    if (ref.path.size() >= 10) ++coverage.long_paths;
  } else {
    ++coverage.no_path;
  }
  for (auto& p : planners) {
    const PlanResult r = p->plan();
    INFO("seed " << seed << " edit " << edit << " " << p->name() << " start (" << w.start.x << ","
                 << w.start.y << ") goal (" << w.goal.x << "," << w.goal.y << ")");
    REQUIRE(r.status == ref.status);
    if (!r.found()) continue;
    REQUIRE(r.cost == ref.cost);
    REQUIRE(r.path.front() == w.start);
    REQUIRE(r.path.back() == w.goal);
    REQUIRE(pathCost(p->graph(), r.path) == r.cost);
    // The planner's grid copy must match the truth.
    for (const Cell c : r.path) REQUIRE(p->graph().cost(c) == w.grid.cost(c));
  }
}

}  // namespace

TEST_CASE("D* and D* Lite equal A* from scratch after every edit", "[planner][property]") {
  constexpr std::uint64_t kSeeds = 2500;
  constexpr int kEdits = 12;
  Coverage coverage;
  for (std::uint64_t seed = 1; seed <= kSeeds; ++seed) {
    SplitMix64 rng(seed * 7919);
    World w;
    const int width = 4 + rng.below(22), height = 4 + rng.below(22);
    w.grid = randomGrid(width, height, 0.05 + 0.35 * rng.uniform(), seed, rng.below(2) == 0);
    if (rng.below(4) == 0) {
      for (int i = 0; i < width * height / 10; ++i) w.grid.setCost(randomCell(w.grid, rng), kUnknownCost);
    }
    w.cost.cost_weight = rng.below(3) == 0 ? 0.0 : 3.0 * rng.uniform();
    w.cost.unknown_is_free = rng.below(3) != 0;
    w.start = randomCell(w.grid, rng);
    w.goal = randomCell(w.grid, rng);

    std::vector<std::unique_ptr<Planner>> planners;
    PlannerOptions o;
    o.cost = w.cost;
    o.canonical_path = rng.below(2) == 0;
    planners.push_back(makePlanner(Algorithm::DStar, w.grid, o));
    planners.push_back(makePlanner(Algorithm::DStarLite, w.grid, o));
    planners.push_back(makePlanner(Algorithm::AStar, w.grid, o));
    for (auto& p : planners) {
      p->setGoal(w.goal);
      p->setStart(w.start);
    }
    checkAgainstReference(w, planners, seed, 0, coverage);
    for (int edit = 1; edit <= kEdits; ++edit) {
      const PlanResult current = referencePlan(w.grid, w.start, w.goal, w.cost);
      std::vector<CellChange> changes;
      switch (rng.below(7)) {
        case 0:
        case 1:  // block or re-cost cells on the current path
          if (current.found()) {
            for (int k = 0; k < 1 + rng.below(3); ++k) {
              const Cell c = current.path[static_cast<std::size_t>(rng.below(static_cast<int>(current.path.size())))];
              changes.push_back({c, rng.below(2) == 0 ? kLethalCost : randomCost(rng)});
            }
            break;
          }
          [[fallthrough]];
        case 2:  // random cells anywhere, any cost; now and then one of them twice (the last cost holds)
          for (int k = 0; k < 1 + rng.below(6); ++k) changes.push_back({randomCell(w.grid, rng), randomCost(rng)});
          if (rng.below(4) == 0) changes.push_back({changes.front().cell, randomCost(rng)});
          break;
        case 3:  // free a block of cells (cost decreases)
        {
          const Cell c = randomCell(w.grid, rng);
          for (int dy = 0; dy < 3; ++dy)
            for (int dx = 0; dx < 3; ++dx)
              if (w.grid.inBounds({c.x + dx, c.y + dy})) changes.push_back({{c.x + dx, c.y + dy}, kFreeCost});
          break;
        }
        case 4:  // move the start along the path, as a vehicle does
          if (current.found() && current.path.size() > 1) {
            w.start = current.path[static_cast<std::size_t>(1 + rng.below(static_cast<int>(std::min<std::size_t>(current.path.size() - 1, 4))))];
          } else {
            w.start = randomCell(w.grid, rng);
          }
          break;
        case 5:  // jump the start anywhere
          w.start = randomCell(w.grid, rng);
          break;
        default:  // sometimes a new goal, otherwise a wall segment
          if (rng.below(3) == 0) {
            w.goal = randomCell(w.grid, rng);
          } else {
            const Cell c = randomCell(w.grid, rng);
            const bool vertical = rng.below(2) == 0;
            for (int k = 0; k < 2 + rng.below(6); ++k) {
              const Cell at{c.x + (vertical ? 0 : k), c.y + (vertical ? k : 0)};
              if (w.grid.inBounds(at)) changes.push_back({at, kLethalCost});
            }
          }
      }
      for (const CellChange& ch : changes) w.grid.setCost(ch.cell, ch.cost);
      for (auto& p : planners) {
        p->updateCells(changes);
        p->setStart(w.start);
        p->setGoal(w.goal);
      }
      checkAgainstReference(w, planners, seed, edit, coverage);
    }
  }
  // Both outcomes compared often: at least a tenth of the 30000 edits each, and thousands of
  // paths of ten cells or more (the incremental planners' real work).
  const std::uint64_t edits = kSeeds * kEdits;
  INFO("found " << coverage.found << ", no path " << coverage.no_path << ", long paths " << coverage.long_paths);
  CHECK(coverage.found >= edits / 10);
  CHECK(coverage.no_path >= edits / 10);
  CHECK(coverage.long_paths >= edits / 10);
}
