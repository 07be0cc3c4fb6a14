#include "agv/planner/planner.hpp"

#include <bit>
#include <cassert>
#include <cmath>
#include <limits>

#include "agv/planner/astar.hpp"
#include "agv/planner/dstar.hpp"
#include "agv/planner/dstar_lite.hpp"

namespace agv::planner {

std::string_view toString(PlanStatus status) {
  switch (status) {
    case PlanStatus::Found: return "found";
    case PlanStatus::NoPath: return "no path";
    case PlanStatus::StartBlocked: return "start blocked";
    case PlanStatus::GoalBlocked: return "goal blocked";
    case PlanStatus::OutOfBounds: return "out of bounds";
    case PlanStatus::Cancelled: return "cancelled";
    case PlanStatus::BudgetExhausted: return "budget exhausted";
  }
  return "unknown";
}

std::string_view toString(Algorithm algorithm) {
  switch (algorithm) {
    case Algorithm::AStar: return "astar";
    case Algorithm::DStar: return "dstar";
    case Algorithm::DStarLite: return "dstarlite";
  }
  return "unknown";
}

bool parseAlgorithm(std::string_view name, Algorithm& out) {
  for (Algorithm a : {Algorithm::AStar, Algorithm::DStar, Algorithm::DStarLite}) {
    if (name == toString(a)) {
      out = a;
      return true;
    }
  }
  return false;
}

std::unique_ptr<Planner> makePlanner(Algorithm algorithm, const OccupancyGrid& grid,
                                     const PlannerOptions& options) {
  switch (algorithm) {
    case Algorithm::AStar: return std::make_unique<AStar>(grid, options);
    case Algorithm::DStar: return std::make_unique<DStar>(grid, options);
    case Algorithm::DStarLite: return std::make_unique<DStarLite>(grid, options);
  }
  return nullptr;
}

int directionOf(Cell a, Cell b) {
  for (int d = 0; d < GridGraph::kDirections; ++d) {
    if (a.x + GridGraph::kDx[static_cast<std::size_t>(d)] == b.x &&
        a.y + GridGraph::kDy[static_cast<std::size_t>(d)] == b.y) {
      return d;
    }
  }
  return -1;
}

Cost pathCost(const GridGraph& graph, std::span<const Cell> path) {
  if (path.empty()) return kInfiniteCost;
  if (!graph.passable(path.front())) return kInfiniteCost;
  Cost total = 0;
  for (std::size_t i = 1; i < path.size(); ++i) {
    const int d = directionOf(path[i - 1], path[i]);
    if (d < 0 || !graph.inBounds(path[i])) return kInfiniteCost;
    const Cost c = graph.arcCost(graph.node(path[i - 1]), d);
    if (c == kInfiniteCost) return kInfiniteCost;
    total += c;
  }
  return total;
}

std::vector<Point2> toWorld(const OccupancyGrid& grid, std::span<const Cell> cells) {
  std::vector<Point2> points;
  points.reserve(cells.size());
  for (const Cell c : cells) points.push_back(grid.cellCenter(c));
  return points;
}

Planner::Planner(const OccupancyGrid& grid, const PlannerOptions& options)
    : graph_(grid, options.cost),
      options_(options),
      geometry_(grid.width(), grid.height(), grid.resolution(), grid.origin(), kFreeCost) {
  geometry_.costs().clear();
  geometry_.costs().shrink_to_fit();
  assert(options.cost.cost_weight >= 0.0 && "a negative cost weight breaks the heuristic");
}

void Planner::setGoal(Cell goal) {
  if (has_goal_ && goal == goal_) return;
  goal_ = goal;
  has_goal_ = true;
  reset();
}

void Planner::setStart(Cell start) {
  if (start == start_) return;
  start_ = start;
  // The planner hears of moves between cells of the map: a start that left it for a while (a
  // pose at the map's edge) moved from the last one it had on it (D* Lite's k_m counts from
  // there; before, such a move went untold, and keys were no longer lower bounds).
  if (!graph_.inBounds(start)) return;
  const Cell from = on_map_start_;
  on_map_start_ = start;
  if (graph_.inBounds(from) && !(from == start)) onStartMoved(graph_.node(from));
}

bool Planner::updateWater(Cell cell, bool water) {
  if (!graph_.inBounds(cell) || !graph_.setWater(cell, water)) return false;
  if (has_goal_) onCostChanged(graph_.node(cell));
  return true;
}

bool Planner::updateCell(Cell cell, std::uint8_t cost) {
  if (!graph_.inBounds(cell) || !graph_.setCost(cell, cost)) return false;
  if (has_goal_) onCostChanged(graph_.node(cell));
  return true;
}

std::size_t Planner::updateCells(std::span<const CellChange> changes) {
  // Every cost first, then the planner told of them at once (D* Lite recomputes a cell next to
  // several changed ones once).
  changed_nodes_.clear();
  bool only_rose = true;
  for (const CellChange& change : changes) {
    if (!graph_.inBounds(change.cell)) continue;
    const std::uint8_t before = graph_.cost(change.cell);
    if (!graph_.setCost(change.cell, change.cost)) continue;
    changed_nodes_.push_back(graph_.node(change.cell));
    only_rose = only_rose && graph_.noCheaper(before, change.cost);
  }
  if (has_goal_ && !changed_nodes_.empty()) onCostsChanged(changed_nodes_, only_rose);
  return changed_nodes_.size();
}

bool Planner::Budget::spend() {
  if (limits.max_expansions != 0 && expansions >= limits.max_expansions) {
    stop_reason = PlanStatus::BudgetExhausted;
    return false;
  }
  ++expansions;
  if ((expansions & 255U) == 0) {
    if (limits.cancel && limits.cancel()) {
      stop_reason = PlanStatus::Cancelled;
      return false;
    }
    if (limits.max_seconds > 0.0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count() >
            limits.max_seconds) {
      stop_reason = PlanStatus::BudgetExhausted;
      return false;
    }
  }
  return true;
}

PlanResult Planner::plan(const PlanBudget& budget, int previous_direction) {
  PlanResult result;
  plan(result, budget, previous_direction);
  return result;
}

void Planner::plan(PlanResult& result, const PlanBudget& budget, int previous_direction) {
  // What the last result held goes; its vectors' memory stays for this one.
  result.status = PlanStatus::NoPath;
  result.path.clear();
  result.world_path.clear();
  result.cost = kInfiniteCost;
  result.expansions = 0;
  if (!has_goal_ || !graph_.inBounds(start_) || !graph_.inBounds(goal_)) {
    result.status = PlanStatus::OutOfBounds;
    return;
  }
  if (!graph_.passable(start_)) {
    result.status = PlanStatus::StartBlocked;
    return;
  }
  if (!graph_.passable(goal_)) {
    result.status = PlanStatus::GoalBlocked;
    return;
  }
  if (start_ == goal_) {
    result.status = PlanStatus::Found;
    result.path.push_back(start_);
    result.world_path.push_back(geometry_.cellCenter(start_));
    result.cost = 0;
    return;
  }
  // The clock is read only for a time budget (a re-plan without one reads none).
  Budget spent{budget, budget.max_seconds > 0.0 ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{}};
  const bool finished = search(spent);
  result.expansions = spent.expansions;
  if (!finished) {
    result.status = spent.stop_reason;
    return;
  }
  result.cost = costToGoal(startNode());
  if (result.cost == kInfiniteCost) {
    result.status = PlanStatus::NoPath;
    return;
  }
  std::vector<Node> native;
  if (!options_.canonical_path) native = nativePath();
  // The canonical path is read where the planner keeps it: no copy.
  const std::span<const Node> nodes = native.empty() ? canonicalPath(previous_direction) : std::span<const Node>(native);
  if (nodes.empty()) {  // no descent to the goal (costs-to-goal that do not lead there)
    result.status = PlanStatus::NoPath;
    return;
  }
  // Cells and world points: the first node's cell by division, each next one by the step from
  // the one before (a path's nodes are neighbours), no division per cell.
  // Written once each (reserve and push_back: no zeroing first).
  result.path.reserve(nodes.size());
  result.world_path.reserve(nodes.size());
  Cell c = graph_.cell(nodes.front());
  const std::int64_t stride = graph_.stride();
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (i > 0) {
      const std::int64_t step = static_cast<std::int64_t>(nodes[i]) - static_cast<std::int64_t>(nodes[i - 1]);
      const int dy = step > 1 ? 1 : step < -1 ? -1 : 0;
      c = {c.x + static_cast<int>(step - dy * stride), c.y + dy};
      assert(c == graph_.cell(nodes[i]) && "a path's nodes are neighbours");
    }
    result.path.push_back(c);
    result.world_path.push_back(geometry_.cellCenter(c));
  }
  result.status = PlanStatus::Found;
  assert(pathCost(graph_, result.path) == result.cost && "planner returned a non-optimal path");
}

std::span<const GridGraph::Node> Planner::canonicalPath(int previous_direction) const {
  descend(canonical_, previous_direction, [this](Node n) { return costToGoal(n); });
  return canonical_;
}

}  // namespace agv::planner
