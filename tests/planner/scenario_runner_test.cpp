#include "agv/planner/scenario_runner.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <map>

#include "agv/planner/map_generator.hpp"
#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

TEST_CASE("limited runs sample evenly across the scenario", "[planner][runner]") {
  CHECK(spreadSample(5, 0) == std::vector<std::size_t>{0, 1, 2, 3, 4});
  CHECK(spreadSample(10, 4) == std::vector<std::size_t>{0, 2, 5, 7});
  CHECK(spreadSample(3, 10).size() == 3);
}

TEST_CASE("median and p99", "[planner][runner]") {
  std::vector<double> v;
  for (int i = 1; i <= 100; ++i) v.push_back(i);
  const Percentiles p = percentiles(v);
  CHECK(p.median == Approx(50.5));
  CHECK(p.p99 == Approx(99));
  CHECK(percentiles({}).median == 0.0);
}

TEST_CASE("generated maps are deterministic and have free aisles", "[planner][runner]") {
  MapGeneratorOptions o;
  o.width = 128;
  o.height = 96;
  o.seed = 4;
  const OccupancyGrid a = generateMap(o), b = generateMap(o);
  CHECK(a == b);
  o.seed = 5;
  CHECK_FALSE(generateMap(o) == a);
  std::size_t lethal = 0;
  for (auto c : a.costs()) lethal += c == kLethalCost ? 1 : 0;
  CHECK(lethal > a.size() / 10);
  CHECK(lethal < a.size() / 2);
}

TEST_CASE("generated queries carry their optimal length", "[planner][runner]") {
  MapGeneratorOptions mo;
  mo.width = 96;
  mo.height = 80;
  const OccupancyGrid grid = generateMap(mo);
  const auto queries = generateQueries(grid, "w.map", 40, 9);
  REQUIRE(queries.size() == 40);
  for (const ScenarioQuery& q : queries) {
    const PlanResult r = referencePlan(grid, q.start, q.goal, CostOptions{0.0, true});
    REQUIRE(r.found());
    CHECK(r.costCells() == Approx(q.optimal_length).epsilon(1e-9));
  }
  for (Algorithm a : allAlgorithms()) {
    BenchOptions o;
    o.algorithm = a;
    o.planner.cost.cost_weight = 0.0;
    const BenchSummary s = runBench(grid, queries, o);
    CHECK(s.queries == 40);
    CHECK(s.mismatches == 0);
    CHECK(s.expansions > 0);
    CHECK(s.median_us > 0);
  }
}

TEST_CASE("a scenario for another map size is refused", "[planner][runner]") {
  std::vector<ScenarioQuery> q(1);
  q[0].map_width = 10;
  q[0].map_height = 10;
  q[0].line = 7;
  CHECK_THROWS_WITH(runBench(OccupancyGrid(12, 10), q, BenchOptions{}),
                    Catch::Contains("query is for a 10x10 map, but the map is 12x10"));
}

/// Runs `dyn` with every algorithm (plain octile costs; from the format's open start, so a first
/// patch of the whole base map builds the map): `queries` queries, `solved` with a path, every
/// length as the scenario says. Returns each algorithm's expansions.
std::map<Algorithm, std::uint64_t> checkEveryAlgorithm(const DynamicScenario& dyn, std::size_t queries, std::size_t solved) {
  std::map<Algorithm, std::uint64_t> expansions;
  for (Algorithm a : allAlgorithms()) {
    BenchOptions o;
    o.algorithm = a;
    o.planner.cost.cost_weight = 0.0;
    const BenchSummary s = runDynamic(initialDynamicGrid(dyn, 0.3), dyn, o);
    INFO(toString(a));
    CHECK(s.queries == queries);
    CHECK(s.solved == solved);
    CHECK(s.mismatches == 0);
    expansions[a] = s.expansions;
  }
  return expansions;
}

TEST_CASE("dynamic scenarios: incremental planners agree with the optimum", "[planner][runner]") {
  MapGeneratorOptions mo;
  mo.width = 128;
  mo.height = 128;
  mo.seed = 2;
  const OccupancyGrid grid = generateMap(mo);
  const DynamicScenario dyn = generateDynamicScenario(grid, "d.patch", 8, 8, 3);
  std::size_t patches = 0, queries = 0;
  for (const DynamicEvent& e : dyn.events) (e.kind == DynamicEvent::Kind::Patch ? patches : queries)++;
  REQUIRE(patches > 10);
  REQUIRE(queries > patches);
  const auto expansions = checkEveryAlgorithm(dyn, queries, queries);
  CHECK(expansions.at(Algorithm::DStarLite) < expansions.at(Algorithm::AStar));  // it keeps its state across patches
}

TEST_CASE("dynamic scenarios: a patch that cuts the goal off, then one that opens it again",
          "[planner][runner]") {
  // 9 x 5 open map; patch 0 is a wall across column 4, patch 1 a one-cell gap in it.
  DynamicScenario dyn;
  dyn.width = 9;
  dyn.height = 5;
  dyn.patches.push_back({1, 5, std::vector<std::uint8_t>(5, kLethalCost), {}});
  dyn.patches.push_back({1, 1, {kFreeCost}, {}});
  const double inf = std::numeric_limits<double>::infinity();
  using K = DynamicEvent::Kind;
  dyn.events = {{K::Query, 0, 0, {}, {0, 2}, {8, 2}, 8.0, 0.5e-8, 1},
                {K::Patch, 1, 0, {4, 0}, {}, {}, 0.0, 0.0, 2},
                {K::Query, 1, 0, {}, {0, 2}, {8, 2}, inf, 0.0, 3},
                {K::Patch, 2, 1, {4, 4}, {}, {}, 0.0, 0.0, 4},
                {K::Query, 2, 0, {}, {0, 2}, {8, 2}, 4 + 4 * std::sqrt(2.0), 0.5e-8, 5}};
  checkEveryAlgorithm(dyn, 3, 2);
  // A file that expects no path where there is one is a mismatch.
  dyn.events.resize(1);
  dyn.events[0].optimal_length = inf;
  const BenchSummary wrong = runDynamic(initialDynamicGrid(dyn, 0.3), dyn, BenchOptions{});
  CHECK(wrong.mismatches == 1);
}

TEST_CASE("dynamic scenarios: a patch of water is entered only from water, and a land patch "
          "dries a cell of it", "[planner][runner]") {
  // 9 x 5 open map. Patch 0 is a column of water across x = 4 (as a patch file writes `W`);
  // patch 1 a land cell in it, at (4, 2).
  DynamicScenario dyn;
  dyn.width = 9;
  dyn.height = 5;
  dyn.patches.push_back({1, 5, std::vector<std::uint8_t>(5, kFreeCost), std::vector<std::uint8_t>(5, 1)});
  dyn.patches.push_back({1, 1, {kFreeCost}, {}});
  const double inf = std::numeric_limits<double>::infinity();
  using K = DynamicEvent::Kind;
  dyn.events = {{K::Query, 0, 0, {}, {0, 2}, {8, 2}, 8.0, 0.5e-8, 1},
                {K::Patch, 1, 0, {4, 0}, {}, {}, 0.0, 0.0, 2},
                {K::Query, 1, 0, {}, {0, 2}, {8, 2}, inf, 0.0, 3},  // land to land across water
                {K::Query, 1, 0, {}, {4, 0}, {4, 4}, 4.0, 0.5e-8, 4},  // along the water
                {K::Query, 1, 0, {}, {3, 0}, {4, 0}, inf, 0.0, 5},  // land into water
                {K::Patch, 2, 1, {4, 2}, {}, {}, 0.0, 0.0, 6},
                // Through the dry cell, straight in and out: no diagonal past a water corner.
                {K::Query, 2, 0, {}, {0, 0}, {8, 0}, 4 + 4 * std::sqrt(2.0), 0.5e-8, 7},
                {K::Query, 2, 0, {}, {4, 0}, {4, 4}, inf, 0.0, 8}};  // the water is cut in two
  checkEveryAlgorithm(dyn, 6, 3);
}

TEST_CASE("navigation in unknown terrain: all algorithms reach the goal at the same cost",
          "[planner][runner]") {
  MapGeneratorOptions mo;
  mo.kind = MapKind::Random;
  mo.width = 80;
  mo.height = 80;
  mo.density = 0.15;
  const OccupancyGrid grid = generateMap(mo);
  const auto queries = generateQueries(grid, "r.map", 6, 5);
  NavigateOptions o;
  o.sense_radius = 6;
  const NavigateReport report = runNavigate(grid, queries, o);
  REQUIRE(report.algorithms.size() == 3);
  CHECK(report.travel_mismatches == 0);
  for (const NavigateSummary& s : report.algorithms) {
    INFO(s.algorithm);
    CHECK(s.reached == queries.size());
    CHECK(s.replans == report.algorithms[0].replans);
    CHECK(s.travelled_cells == Approx(report.algorithms[0].travelled_cells));
  }
  // The vehicle learns the map as it goes, so it travels at least the optimal length.
  double optimal = 0;
  for (const ScenarioQuery& q : queries) optimal += q.optimal_length;
  CHECK(report.algorithms[0].travelled_cells >= optimal - 1e-6);
  const NavigateSummary& lite = report.algorithms[0];
  const NavigateSummary& astar = report.algorithms[2];
  REQUIRE(lite.algorithm == "dstarlite");
  REQUIRE(astar.algorithm == "astar");
  CHECK(lite.expansions * 3 < astar.expansions);
  CHECK(lite.speedup_vs_astar > 0);
}
