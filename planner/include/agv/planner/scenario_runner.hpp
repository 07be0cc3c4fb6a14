#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "agv/planner/map_io.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner {

/// Called now and then during long runs with (done, total).
using ProgressFn = std::function<void(std::size_t done, std::size_t total)>;

/// Picks `limit` items spread evenly over `count` (all of them if limit is 0 or >= count), so that a
/// limited run still covers every bucket of a scenario, from short queries to long ones.
std::vector<std::size_t> spreadSample(std::size_t count, std::size_t limit);

struct Percentiles {
  double median = 0.0;
  double p99 = 0.0;
};
Percentiles percentiles(std::vector<double> values);

/// A query whose result differed from the scenario's optimal length.
struct Mismatch {
  int line = 0;
  Cell start;
  Cell goal;
  double expected = 0.0;
  double got = 0.0;  ///< infinity if no path was found
  PlanStatus status = PlanStatus::NoPath;
};

struct BenchOptions {
  Algorithm algorithm = Algorithm::DStarLite;
  PlannerOptions planner;
  std::size_t limit = 0;
  /// An answer is exact when it is within half a unit of the last digit the scenario printed,
  /// plus this much relative slack. The slack covers the publishers' own arithmetic: the
  /// random512-10-0 file prints 6 significant digits that are up to 1.2e-8 (relative) beyond
  /// half a unit off the exact length (503.293 for 503.2935060). 1e-7 is 1e-4 cell at 1000
  /// cells, below the smallest difference between two octile lengths of paths that short
  /// (|a + b sqrt 2| >= 1 / (2.9 b), 3.4e-4 for b = 1000 diagonal moves): exact, still.
  double tolerance = 1e-7;
  ProgressFn progress;
};

struct BenchSummary {
  std::size_t queries = 0;
  std::size_t solved = 0;
  std::size_t mismatches = 0;
  double max_abs_error = 0.0;
  /// The largest difference beyond the printed precision, relative to the expected length (0
  /// when every answer is within half a unit of the printed digits).
  double max_excess_relative = 0.0;
  double median_us = 0.0;
  double p99_us = 0.0;
  double expansions_per_sec = 0.0;
  std::uint64_t expansions = 0;
  double total_ms = 0.0;
  double state_bytes_per_cell = 0.0;  ///< peak planner state / map cells
  std::vector<Mismatch> first_mismatches;  ///< up to 10
};

/// Throws MapFormatError (naming `scenario_name` and the line) if a query was made for a map of
/// another size than `grid`.
void checkScenarioFits(const OccupancyGrid& grid, const std::vector<ScenarioQuery>& queries,
                       const std::string& scenario_name);

/// Solves each query with one planner (a new goal per query) and compares with the optimum.
/// Throws MapFormatError if the scenario was made for a map of another size.
BenchSummary runBench(const OccupancyGrid& grid, const std::vector<ScenarioQuery>& queries,
                      const BenchOptions& options);

/// Runs a GPPC dynamic scenario from `base` (initialDynamicGrid() for the format's open start, or
/// a map of the same size that stands for it): patches are applied to the same planner, which keeps its state
/// (D* and D* Lite re-plan incrementally; A* from scratch). Query time includes the update.
BenchSummary runDynamic(const OccupancyGrid& base, const DynamicScenario& scenario,
                        const BenchOptions& options);

struct NavigateOptions {
  std::vector<Algorithm> algorithms{Algorithm::DStarLite, Algorithm::DStar, Algorithm::AStar};
  CostOptions cost{0.0, true};
  int sense_radius = 10;  ///< cells, Euclidean
  std::size_t limit = 0;
  ProgressFn progress;
};

struct NavigateSummary {
  std::string algorithm;
  std::size_t queries = 0;
  std::size_t reached = 0;
  std::uint64_t replans = 0;  ///< plans after the first of each query (one per sensing that changed the map)
  double total_plan_ms = 0.0;  ///< all plan calls including the first, and the map updates
  double first_plan_ms = 0.0;  ///< of which the first plan of each query (with its map update)
  std::uint64_t first_expansions = 0;  ///< expansions of the first plans (of `expansions`)
  double median_replan_us = 0.0;
  double p99_replan_us = 0.0;
  std::uint64_t expansions = 0;
  double travelled_cells = 0.0;  ///< sum over queries of the travelled cost
  double speedup_vs_astar = 0.0;  ///< A*'s total_plan_ms / ours; 0 if A* did not run
};

struct NavigateReport {
  std::vector<NavigateSummary> algorithms;
  std::size_t queries = 0;
  /// Queries where the algorithms' travelled costs differ (must be 0: all are optimal and use the
  /// same canonical path).
  std::size_t travel_mismatches = 0;
};

/// Navigation in unknown terrain: the vehicle knows no obstacles at first, senses the true map
/// within the sense radius, moves one cell along its current path, and re-plans whenever sensing
/// changed what it knows, until it reaches the goal. Every algorithm drives the same queries.
NavigateReport runNavigate(const OccupancyGrid& truth, const std::vector<ScenarioQuery>& queries,
                           const NavigateOptions& options);

/// Makes `count` queries between random reachable free cells, with optimal lengths from A*.
std::vector<ScenarioQuery> generateQueries(const OccupancyGrid& grid, const std::string& map_name,
                                           std::size_t count, std::uint32_t seed);

/// Makes a dynamic scenario: for each of `goals` goals, a vehicle start that walks along the
/// optimal path, with obstacle patches dropped ahead of it (and some removed again) between
/// queries; optimal lengths from A* on the patched map.
DynamicScenario generateDynamicScenario(const OccupancyGrid& grid, const std::string& patch_file,
                                        std::size_t goals, std::size_t steps_per_goal,
                                        std::uint32_t seed);

}  // namespace agv::planner
