// Every map in ../shared/data/movingai: each query's cost equals the optimal length of the
// scenario (relative tolerance 1e-4), for all three algorithms. Large maps are sampled here (the
// agv-plan tool runs them all); small ones run completely.
#include <catch2/catch.hpp>
#include <filesystem>

#include "agv/planner/map_io.hpp"
#include "agv/planner/scenario_runner.hpp"

using namespace agv::planner;
namespace fs = std::filesystem;

namespace {

struct Benchmark {
  std::string map;
  std::string scen;
  std::size_t limit;  // 0: every query
};

const fs::path kData = fs::path(AGV_SHARED_DATA) / "movingai";

std::vector<Benchmark> benchmarks() {
  return {
      {"arena.map", "arena.map.scen", 0},
      {"ht_chantry.map", "ht_chantry.map.scen", 0},
      {"warehouse-10-20-10-2-1.map", "warehouse-10-20-10-2-1-even-1.scen", 0},
      {"random512-10-0.map", "random512-10-0.map.scen", 60},
      {"maze512-1-0.map", "maze512-1-0.map.scen", 12},
      {"Berlin_0_1024.map", "Berlin_0_1024.map.scen", 12},
  };
}

}  // namespace

TEST_CASE("the shared Moving AI data is all covered", "[planner][movingai]") {
  REQUIRE(fs::is_directory(kData));
  std::size_t maps = 0;
  for (const auto& e : fs::directory_iterator(kData)) maps += e.path().extension() == ".map" ? 1 : 0;
  CHECK(maps == benchmarks().size());
}

TEST_CASE("optimal lengths on the Moving AI benchmarks", "[planner][movingai]") {
  const Algorithm algo = GENERATE(Algorithm::AStar, Algorithm::DStar, Algorithm::DStarLite);
  for (const Benchmark& b : benchmarks()) {
    // D* has no heuristic and expands a disc around the goal: sample it harder on large maps.
    const std::size_t limit = algo == Algorithm::DStar && b.limit != 0 ? std::max<std::size_t>(4, b.limit / 3) : b.limit;
    const OccupancyGrid grid = loadMovingAiMap(kData / b.map);
    const auto queries = loadScenario(kData / b.scen);
    REQUIRE(!queries.empty());
    BenchOptions o;
    o.algorithm = algo;
    o.planner.cost.cost_weight = 0.0;
    o.limit = limit;
    const BenchSummary s = runBench(grid, queries, o);
    INFO(b.map << " with " << toString(algo));
    if (!s.first_mismatches.empty()) {
      const Mismatch& m = s.first_mismatches.front();
      INFO("first mismatch: line " << m.line << " expected " << m.expected << " got " << m.got);
      CHECK(s.mismatches == 0);
    }
    CHECK(s.mismatches == 0);
    CHECK(s.solved == s.queries);
    CHECK(s.queries == (limit == 0 ? queries.size() : std::min(limit, queries.size())));
  }
}
