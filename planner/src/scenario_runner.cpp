#include "agv/planner/scenario_runner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "agv/planner/astar.hpp"
#include "agv/planner/map_generator.hpp"

namespace agv::planner {

namespace {

using Clock = std::chrono::steady_clock;

double microsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

/// Records one planning result against its expected optimal length.
class ResultTally {
 public:
  ResultTally(BenchSummary& summary, double tolerance) : s_(summary), tolerance_(tolerance) {}

  void add(const PlanResult& r, double micros, double expected, double half_unit, int line, Cell start,
           Cell goal, std::size_t memory_bytes, std::size_t cells) {
    ++s_.queries;
    times_.push_back(micros);
    s_.expansions += r.expansions;
    s_.total_ms += micros / 1000.0;
    s_.state_bytes_per_cell = std::max(
        s_.state_bytes_per_cell, static_cast<double>(memory_bytes) / static_cast<double>(cells));
    const double got = r.found() ? r.costCells() : std::numeric_limits<double>::infinity();
    if (std::isinf(expected)) {  // the file expects no path
      if (r.found()) {
        ++s_.mismatches;
        if (s_.first_mismatches.size() < 10) {
          s_.first_mismatches.push_back({line, start, goal, expected, got, r.status});
        }
      }
      return;
    }
    if (r.found()) {
      ++s_.solved;
      s_.max_abs_error = std::max(s_.max_abs_error, std::abs(got - expected));
      s_.max_excess_relative =
          std::max(s_.max_excess_relative, (std::abs(got - expected) - half_unit) / std::max(1.0, expected));
    }
    if (!r.found() || std::abs(got - expected) > half_unit + tolerance_ * std::max(1.0, expected)) {
      ++s_.mismatches;
      if (s_.first_mismatches.size() < 10) {
        s_.first_mismatches.push_back({line, start, goal, expected, got, r.status});
      }
    }
  }

  void finish() {
    const Percentiles p = percentiles(times_);
    s_.median_us = p.median;
    s_.p99_us = p.p99;
    s_.expansions_per_sec =
        s_.total_ms > 0 ? static_cast<double>(s_.expansions) / (s_.total_ms / 1000.0) : 0.0;
  }

 private:
  BenchSummary& s_;
  double tolerance_;
  std::vector<double> times_;
};

Cell randomFreeCell(const OccupancyGrid& grid, SplitMix64& rng) {
  for (int attempt = 0; attempt < 100000; ++attempt) {
    const Cell c{rng.below(grid.width()), rng.below(grid.height())};
    if (grid.cost(c) < kInscribedCost) return c;
  }
  return {-1, -1};
}

}  // namespace

std::vector<std::size_t> spreadSample(std::size_t count, std::size_t limit) {
  std::vector<std::size_t> picked;
  if (limit == 0 || limit >= count) {
    picked.resize(count);
    for (std::size_t i = 0; i < count; ++i) picked[i] = i;
    return picked;
  }
  picked.reserve(limit);
  for (std::size_t i = 0; i < limit; ++i) picked.push_back(i * count / limit);
  return picked;
}

Percentiles percentiles(std::vector<double> values) {
  if (values.empty()) return {};
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  const double median = n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
  const auto k = static_cast<std::size_t>(std::ceil(0.99 * static_cast<double>(n)));
  return {median, values[std::clamp<std::size_t>(k, 1, n) - 1]};
}

void checkScenarioFits(const OccupancyGrid& grid, const std::vector<ScenarioQuery>& queries,
                       const std::string& scenario_name) {
  for (const ScenarioQuery& q : queries) {
    if (q.map_width != grid.width() || q.map_height != grid.height()) {
      throw MapFormatError(scenario_name, q.line,
                           "query is for a " + std::to_string(q.map_width) + "x" +
                               std::to_string(q.map_height) + " map, but the map is " +
                               std::to_string(grid.width()) + "x" + std::to_string(grid.height()));
    }
  }
}

BenchSummary runBench(const OccupancyGrid& grid, const std::vector<ScenarioQuery>& queries,
                      const BenchOptions& options) {
  checkScenarioFits(grid, queries, "scenario");
  BenchSummary summary;
  ResultTally tally(summary, options.tolerance);
  auto planner = makePlanner(options.algorithm, grid, options.planner);
  const auto picked = spreadSample(queries.size(), options.limit);
  for (std::size_t i = 0; i < picked.size(); ++i) {
    const ScenarioQuery& q = queries[picked[i]];
    const auto t0 = Clock::now();
    planner->setGoal(q.goal);
    planner->setStart(q.start);
    const PlanResult r = planner->plan();
    const double us = microsSince(t0);
    tally.add(r, us, q.optimal_length, q.optimal_half_unit, q.line, q.start, q.goal, planner->memoryBytes(), grid.size());
    if (options.progress && (i % 64 == 63 || i + 1 == picked.size())) options.progress(i + 1, picked.size());
  }
  tally.finish();
  return summary;
}

BenchSummary runDynamic(const OccupancyGrid& base, const DynamicScenario& scenario,
                        const BenchOptions& options) {
  if (base.width() != scenario.width || base.height() != scenario.height) {
    throw MapFormatError("dynamic scenario", 3,
                         "the scenario's map is " + std::to_string(scenario.width) + " x " +
                             std::to_string(scenario.height) + ", the base map " +
                             std::to_string(base.width()) + " x " + std::to_string(base.height()));
  }
  BenchSummary summary;
  ResultTally tally(summary, options.tolerance);
  OccupancyGrid current = base;
  auto planner = makePlanner(options.algorithm, base, options.planner);
  std::vector<CellChange> pending;
  std::vector<TerrainChange> pending_water;
  std::size_t queries = 0;
  for (const DynamicEvent& e : scenario.events) queries += e.kind == DynamicEvent::Kind::Query ? 1 : 0;
  const std::size_t limit = options.limit == 0 ? queries : std::min(options.limit, queries);
  std::size_t done = 0;
  for (const DynamicEvent& e : scenario.events) {
    if (done >= limit) break;
    if (e.kind == DynamicEvent::Kind::Patch) {
      if (e.patch_id < 0 || static_cast<std::size_t>(e.patch_id) >= scenario.patches.size()) {
        throw MapFormatError("dynamic scenario", e.line,
                             "patch id " + std::to_string(e.patch_id) + " does not exist");
      }
      const MapPatch& patch = scenario.patches[static_cast<std::size_t>(e.patch_id)];
      for (const TerrainChange& t : patchTerrainChanges(current, patch, e.at)) {
        current.setWater(t.cell, t.water);
        pending_water.push_back(t);
      }
      for (const CellChange& c : patchChanges(current, patch, e.at)) {
        current.setCost(c.cell, c.cost);
        pending.push_back(c);
      }
      continue;
    }
    const auto t0 = Clock::now();
    for (const TerrainChange& t : pending_water) planner->updateWater(t.cell, t.water);
    pending_water.clear();
    planner->updateCells(pending);
    pending.clear();
    planner->setGoal(e.goal);
    planner->setStart(e.start);
    const PlanResult r = planner->plan();
    const double us = microsSince(t0);
    tally.add(r, us, e.optimal_length, e.optimal_half_unit, e.line, e.start, e.goal, planner->memoryBytes(), base.size());
    ++done;
    if (options.progress && (done % 64 == 0 || done == limit)) options.progress(done, limit);
  }
  tally.finish();
  return summary;
}

NavigateReport runNavigate(const OccupancyGrid& truth, const std::vector<ScenarioQuery>& queries,
                           const NavigateOptions& options) {
  NavigateReport report;
  const GridGraph truth_graph(truth, options.cost);
  const auto picked = spreadSample(queries.size(), options.limit);
  report.queries = picked.size();
  std::vector<std::vector<double>> replan_us(options.algorithms.size());
  for (Algorithm a : options.algorithms) {
    NavigateSummary s;
    s.algorithm = std::string(toString(a));
    s.queries = picked.size();
    report.algorithms.push_back(s);
  }
  const int r = options.sense_radius;
  std::vector<CellChange> changes;
  auto sense = [&](OccupancyGrid& known, Cell at) {
    changes.clear();
    for (int dy = -r; dy <= r; ++dy) {
      for (int dx = -r; dx <= r; ++dx) {
        if (dx * dx + dy * dy > r * r) continue;
        const Cell c{at.x + dx, at.y + dy};
        if (!truth.inBounds(c) || known.cost(c) == truth.cost(c)) continue;
        known.setCost(c, truth.cost(c));
        changes.push_back({c, truth.cost(c)});
      }
    }
  };
  const std::size_t max_steps = 4 * truth.size() + 16;
  for (std::size_t qi = 0; qi < picked.size(); ++qi) {
    const ScenarioQuery& q = queries[picked[qi]];
    std::vector<Cost> travelled(options.algorithms.size(), kInfiniteCost);
    for (std::size_t ai = 0; ai < options.algorithms.size(); ++ai) {
      NavigateSummary& s = report.algorithms[ai];
      OccupancyGrid known(truth.width(), truth.height(), truth.resolution(), truth.origin(), kFreeCost);
      PlannerOptions popts;
      popts.cost = options.cost;
      popts.canonical_path = true;
      popts.replanning = true;  // made as a vehicle's is: what re-planning needs from the start
      auto planner = makePlanner(options.algorithms[ai], known, popts);
      Cell pos = q.start;
      int previous_direction = -1;
      sense(known, pos);
      auto t0 = Clock::now();
      planner->setGoal(q.goal);
      planner->setStart(pos);
      planner->updateCells(changes);
      PlanResult plan = planner->plan({}, previous_direction);
      const double first_ms = microsSince(t0) / 1000.0;
      s.total_plan_ms += first_ms;
      s.first_plan_ms += first_ms;
      s.expansions += plan.expansions;
      s.first_expansions += plan.expansions;
      std::size_t along = 0;
      Cost cost = 0;
      std::size_t steps = 0;
      bool failed = false;
      while (!(pos == q.goal)) {
        if (!plan.found() || along + 1 >= plan.path.size() || ++steps > max_steps) {
          failed = true;
          break;
        }
        const Cell next = plan.path[++along];
        const int d = directionOf(pos, next);
        const Cost arc = d < 0 ? kInfiniteCost : truth_graph.arcCost(truth_graph.node(pos), d);
        if (arc == kInfiniteCost) {  // would drive into an obstacle: a planner bug
          failed = true;
          break;
        }
        cost += arc;
        pos = next;
        previous_direction = d;
        // The start's move is planner work too (D* Lite's k_m, its first search's hand-over to
        // the heap): timed with the re-plan it precedes, or alone when nothing changed.
        t0 = Clock::now();
        planner->setStart(pos);
        const double moved_us = microsSince(t0);
        sense(known, pos);
        if (changes.empty()) {
          s.total_plan_ms += moved_us / 1000.0;
        } else {
          t0 = Clock::now();
          planner->updateCells(changes);
          planner->plan(plan, {}, previous_direction);  // into the last result's memory
          const double us = moved_us + microsSince(t0);
          s.total_plan_ms += us / 1000.0;
          s.expansions += plan.expansions;
          replan_us[ai].push_back(us);
          ++s.replans;
          along = 0;
        }
      }
      if (!failed) {
        ++s.reached;
        travelled[ai] = cost;
        s.travelled_cells += costInCells(cost);
      }
    }
    if (std::adjacent_find(travelled.begin(), travelled.end(), std::not_equal_to<>()) !=
        travelled.end()) {
      ++report.travel_mismatches;
    }
    if (options.progress) options.progress(qi + 1, picked.size());
  }
  double astar_ms = 0.0;
  for (std::size_t ai = 0; ai < options.algorithms.size(); ++ai) {
    const Percentiles p = percentiles(replan_us[ai]);
    report.algorithms[ai].median_replan_us = p.median;
    report.algorithms[ai].p99_replan_us = p.p99;
    if (options.algorithms[ai] == Algorithm::AStar) astar_ms = report.algorithms[ai].total_plan_ms;
  }
  for (NavigateSummary& s : report.algorithms) {
    if (astar_ms > 0 && s.total_plan_ms > 0) s.speedup_vs_astar = astar_ms / s.total_plan_ms;
  }
  return report;
}

std::vector<ScenarioQuery> generateQueries(const OccupancyGrid& grid, const std::string& map_name,
                                           std::size_t count, std::uint32_t seed) {
  SplitMix64 rng(seed);
  PlannerOptions popts;
  popts.cost.cost_weight = 0.0;
  AStar oracle(grid, popts);
  std::vector<ScenarioQuery> queries;
  std::size_t attempts = 0;
  while (queries.size() < count && attempts++ < count * 100 + 100) {
    const Cell s = randomFreeCell(grid, rng), g = randomFreeCell(grid, rng);
    if (s.x < 0 || g.x < 0 || s == g) continue;
    oracle.setGoal(g);
    oracle.setStart(s);
    const PlanResult r = oracle.plan();
    if (!r.found()) continue;
    ScenarioQuery q;
    q.map = map_name;
    q.map_width = grid.width();
    q.map_height = grid.height();
    q.start = s;
    q.goal = g;
    q.optimal_length = r.costCells();
    q.bucket = static_cast<int>(q.optimal_length / 4.0);
    queries.push_back(q);
  }
  std::stable_sort(queries.begin(), queries.end(),
                   [](const ScenarioQuery& a, const ScenarioQuery& b) { return a.bucket < b.bucket; });
  return queries;
}

DynamicScenario generateDynamicScenario(const OccupancyGrid& grid, const std::string& patch_file,
                                        std::size_t goals, std::size_t steps_per_goal,
                                        std::uint32_t seed) {
  SplitMix64 rng(seed);
  DynamicScenario dyn;
  dyn.patch_file = patch_file;
  dyn.width = grid.width();
  dyn.height = grid.height();
  // The format's map starts fully passable: patch 0 is the whole base map, pasted first.
  {
    MapPatch base{grid.width(), grid.height(), {}, {}};
    base.costs.reserve(grid.size());
    for (int y = 0; y < grid.height(); ++y) {
      for (int x = 0; x < grid.width(); ++x) {
        base.costs.push_back(grid.cost({x, y}) >= kInscribedCost ? kLethalCost : kFreeCost);
      }
    }
    dyn.patches.push_back(std::move(base));
    dyn.events.push_back({DynamicEvent::Kind::Patch, 0, 0, {0, 0}, {}, {}, 0.0, 0});
  }
  OccupancyGrid current = grid;
  PlannerOptions popts;
  popts.cost.cost_weight = 0.0;
  AStar oracle(grid, popts);
  std::vector<std::pair<Cell, MapPatch>> placed;  // obstacle patches, for later removal
  auto query = [&](Cell s, Cell g) {
    oracle.setGoal(g);
    oracle.setStart(s);
    return oracle.plan();
  };
  auto apply = [&](const MapPatch& p, Cell at) {
    auto changes = patchChanges(current, p, at);
    std::vector<CellChange> undo;
    for (const CellChange& c : changes) {
      undo.push_back({c.cell, current.cost(c.cell)});
      current.setCost(c.cell, c.cost);
    }
    oracle.updateCells(changes);
    return undo;
  };
  for (std::size_t gi = 0; gi < goals; ++gi) {
    Cell start = randomFreeCell(current, rng), goal = randomFreeCell(current, rng);
    if (start.x < 0 || goal.x < 0 || start == goal) continue;
    PlanResult r = query(start, goal);
    if (!r.found()) continue;
    const int bucket = static_cast<int>(r.costCells() / 4.0);
    dyn.events.push_back({DynamicEvent::Kind::Query, bucket, 0, {}, start, goal, r.costCells(), 0});
    for (std::size_t step = 0; step < steps_per_goal && r.path.size() > 2; ++step) {
      const std::size_t advance = std::min<std::size_t>(r.path.size() - 1, 2 + static_cast<std::size_t>(rng.below(5)));
      start = r.path[advance];
      if (start == goal) break;
      MapPatch patch;
      Cell at;
      if (!placed.empty() && rng.below(4) == 0) {
        // Clear an earlier obstacle patch again (a cost decrease).
        const std::size_t k = static_cast<std::size_t>(rng.below(static_cast<int>(placed.size())));
        at = placed[k].first;
        patch = placed[k].second;
        std::fill(patch.costs.begin(), patch.costs.end(), kFreeCost);
        placed.erase(placed.begin() + static_cast<std::ptrdiff_t>(k));
      } else {
        // Drop an obstacle on the path a few cells ahead of the vehicle.
        const std::size_t ahead = std::min(r.path.size() - 1, advance + 2 + static_cast<std::size_t>(rng.below(8)));
        patch.width = 1 + rng.below(4);
        patch.height = 1 + rng.below(4);
        patch.costs.assign(static_cast<std::size_t>(patch.width * patch.height), kLethalCost);
        at = {r.path[ahead].x - patch.width / 2, r.path[ahead].y - patch.height / 2};
        // A patch lies inside the map (the format's rule): clip it to the map.
        const int x0 = std::max(at.x, 0), y0 = std::max(at.y, 0);
        const int x1 = std::min(at.x + patch.width, grid.width()), y1 = std::min(at.y + patch.height, grid.height());
        if (x1 <= x0 || y1 <= y0) continue;
        at = {x0, y0};
        patch.width = x1 - x0;
        patch.height = y1 - y0;
        patch.costs.assign(static_cast<std::size_t>(patch.width * patch.height), kLethalCost);
      }
      const bool covers = [&] {
        for (Cell c : {start, goal}) {
          if (c.x >= at.x && c.x < at.x + patch.width && c.y >= at.y && c.y < at.y + patch.height) return true;
        }
        return false;
      }();
      if (covers) continue;
      const auto undo = apply(patch, at);
      PlanResult next = query(start, goal);
      if (!next.found()) {  // this patch would cut the goal off: take it back
        for (const CellChange& c : undo) current.setCost(c.cell, c.cost);
        oracle.updateCells(undo);
        r = query(start, goal);
        continue;
      }
      if (patch.costs.front() == kLethalCost) placed.emplace_back(at, patch);
      dyn.events.push_back({DynamicEvent::Kind::Patch, bucket, static_cast<int>(dyn.patches.size()), at, {}, {}, 0.0, 0});
      dyn.patches.push_back(patch);
      dyn.events.push_back({DynamicEvent::Kind::Query, bucket, 0, {}, start, goal, next.costCells(), 0});
      r = std::move(next);
    }
  }
  return dyn;
}

}  // namespace agv::planner
