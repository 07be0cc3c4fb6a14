#pragma once

#include <bit>
#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "agv/planner/grid_graph.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// Outcome of a planning call (OMPL PlannerStatus idea with nav2's error taxonomy).
enum class PlanStatus {
  Found,            ///< a path from start to goal; PlanResult::path holds it
  NoPath,           ///< the search finished: the goal cannot be reached from the start
  StartBlocked,     ///< the start cell is not passable
  GoalBlocked,      ///< the goal cell is not passable
  OutOfBounds,      ///< start or goal lies outside the grid
  Cancelled,        ///< PlanBudget::cancel returned true; incremental planners resume next call
  BudgetExhausted,  ///< the expansion or time budget ran out; incremental planners resume
};
std::string_view toString(PlanStatus status);

/// Limits on one planning call. Zero means unlimited.
struct PlanBudget {
  std::uint64_t max_expansions = 0;
  double max_seconds = 0.0;
  /// Polled every few hundred expansions; return true to stop the search.
  std::function<bool()> cancel;
};

struct PlanResult {
  PlanStatus status = PlanStatus::NoPath;
  std::vector<Cell> path;          ///< start ... goal when Found
  std::vector<Point2> world_path;  ///< the same path as cell centres in the map frame, metres
  Cost cost = kInfiniteCost;       ///< path cost in cost units (kCostScale per straight free move)
  std::uint64_t expansions = 0;    ///< states expanded by this call
  bool found() const { return status == PlanStatus::Found; }
  /// Path cost in cells (Moving AI lengths); multiply by the resolution for metres.
  double costCells() const { return costInCells(cost); }
};

/// Centres of `cells` in the map frame of `grid` (metres).
std::vector<Point2> toWorld(const OccupancyGrid& grid, std::span<const Cell> cells);

struct PlannerOptions {
  CostOptions cost;
  /// Extract the path by descending cost-to-goal with a fixed tie-break (prefer the previous
  /// direction, then the direction closest to the goal) instead of each algorithm's own pointers.
  /// Every optimal planner then returns the very same path. D* Lite always does this.
  bool canonical_path = false;
  /// The planner will be told of start moves and cost changes and re-plan (a vehicle's, or
  /// `agv-plan navigate`'s): it makes its re-planning state with the rest at construction, so
  /// that its first re-plan does not allocate (D* Lite reserves its heap's first 4096 entries,
  /// 96 KiB). Off (single queries, `agv-plan bench`), that state is made at the first re-plan,
  /// and never if none comes.
  bool replanning = false;
};

/// The interface of all grid planners. A planner keeps its own copy of the grid costs, searches
/// backwards from the goal (A* too, so that all three compute cost-to-goal), and is told of cost
/// changes through updateCell(s). Incremental planners (D*, D* Lite) keep their search state across
/// start moves and cost changes; A* searches from scratch each call. Not thread-safe.
class Planner {
 public:
  Planner(const OccupancyGrid& grid, const PlannerOptions& options);
  virtual ~Planner() = default;
  Planner(const Planner&) = delete;
  Planner& operator=(const Planner&) = delete;

  virtual std::string_view name() const = 0;

  /// Sets the goal; discards the search state if it differs from the current goal.
  void setGoal(Cell goal);
  /// Moves the start (the vehicle's cell); incremental planners keep their state.
  void setStart(Cell start);
  /// Reports a changed cell cost; returns whether it differed from what the planner knew.
  bool updateCell(Cell cell, std::uint8_t cost);
  /// Reports a cell turned to water (Moving AI `W`) or back to land; returns whether it changed.
  /// To the planners it is a change of the arcs at the cell, like a cost change.
  bool updateWater(Cell cell, bool water);
  /// Reports many changed cells; returns how many actually changed.
  std::size_t updateCells(std::span<const CellChange> changes);
  /// Plans (or re-plans, for incremental planners) from the current start to the goal.
  /// `previous_direction` (0..7, or -1) is the direction of the vehicle's last move, used by the
  /// canonical path tie-break to keep going straight.
  PlanResult plan(const PlanBudget& budget = {}, int previous_direction = -1);
  /// The same into `result`, whose vectors' memory is used again: a loop that re-plans into
  /// one result (`agv-plan navigate`'s) allocates nothing for its paths once they stop growing.
  void plan(PlanResult& result, const PlanBudget& budget = {}, int previous_direction = -1);

  Cell start() const { return start_; }
  Cell goal() const { return goal_; }
  const GridGraph& graph() const { return graph_; }
  const PlannerOptions& options() const { return options_; }
  /// Bytes of search state the planner holds now (grid copy included).
  virtual std::size_t memoryBytes() const = 0;

 protected:
  using Node = GridGraph::Node;

  /// Search state carried between calls of run().
  struct Budget {
    const PlanBudget& limits;
    std::chrono::steady_clock::time_point started;
    std::uint64_t expansions = 0;
    PlanStatus stop_reason = PlanStatus::Found;
    /// Counts one expansion; returns false when the search must stop now.
    bool spend();
  };

  /// Forget all search state (new goal).
  virtual void reset() = 0;
  /// The start moved from `from` to the current start.
  virtual void onStartMoved(Node from) { (void)from; }
  /// The cost of `node` changed in graph_ (already applied).
  virtual void onCostChanged(Node node) = 0;
  /// The costs of `nodes` changed in graph_, all of them applied (updateCells); `only_rose`:
  /// every change blocked its cell or kept it passable at no lower cost (no move got cheaper
  /// or appeared). By default onCostChanged for each.
  virtual void onCostsChanged(std::span<const Node> nodes, bool only_rose) {
    (void)only_rose;
    for (const Node n : nodes) onCostChanged(n);
  }
  /// Runs the search until the start's cost-to-goal is final or the budget stops it. Returns false
  /// if stopped by the budget (the reason is in budget.stop_reason).
  virtual bool search(Budget& budget) = 0;
  /// Cost-to-goal of `node` as the finished search knows it (infinite if unknown).
  virtual Cost costToGoal(Node node) const = 0;
  /// The algorithm's own path from start (pointers); empty if it has none.
  virtual std::vector<Node> nativePath() const { return {}; }

  Node startNode() const { return graph_.node(start_); }
  Node goalNode() const { return graph_.node(goal_); }

  GridGraph graph_;

  /// The canonical path: a greedy descent on cost-to-goal. Virtual so that a planner can run
  /// descend() with its own cost-to-goal inlined (eight lookups per cell of the path). The
  /// nodes stay valid until the planner changes (the default keeps them in canonical_).
  virtual std::span<const Node> canonicalPath(int previous_direction) const;
  mutable std::vector<Node> canonical_;  ///< the default canonicalPath's (and A*'s) last path
  /// `stop(node, direction)` is asked after every step: true ends the descent there (the caller
  /// splices a known rest on); the path then ends at that node.
  struct NeverStop {
    bool operator()(Node, int) const { return false; }
  };
  /// Into `path` (its memory used again), empty if the descent finds no way to the goal.
  template <typename CostToGoal, typename Stop = NeverStop>
  void descend(std::vector<Node>& path, int previous_direction, CostToGoal cost_to_goal, Stop stop = {}) const;

 private:

  PlannerOptions options_;
  OccupancyGrid geometry_;  ///< size, resolution and origin of the map (no costs), for world paths
  Cell start_{};
  Cell on_map_start_{};  ///< the last start inside the map (setStart)
  Cell goal_{};
  bool has_goal_ = false;
  std::vector<Node> changed_nodes_;  ///< updateCells' changed cells (kept for its capacity)
};

template <typename CostToGoal, typename Stop>
void Planner::descend(std::vector<Node>& path, int previous_direction, CostToGoal cost_to_goal, Stop stop) const {
  // Greedy descent on cost-to-goal. Among successors that keep the path optimal, prefer the
  // previous direction (fewest turns), then the direction closest to the straight line to the goal.
  path.clear();
  path.push_back(startNode());
  const Node goal = goalNode();
  const Cell goal_cell = goal_;
  int dir = previous_direction;
  Node at = startNode();
  const std::size_t limit = graph_.nodeCount();
  // The preference of a direction is minus its cosine with the straight line to the goal; the
  // line's length is the same for all eight, so it is left out (the order is the same).
  constexpr double kInverseLength[2] = {1.0, 0.70710678118654752440};
  // The cost-to-goal of `at`: no successor's total is below it once the search has stopped
  // (A*'s open costs are upper bounds; an inconsistent state of D* or D* Lite is keyed no lower
  // than the start, which with a consistent heuristic puts its total at or above), so a move in
  // the previous direction that reaches it is the one the full look below would choose: the
  // fewest turns win among equals. Most cells of a path are passed straight through on one read
  // instead of eight.
  Cost here_cost = cost_to_goal(at);
  while (at != goal && path.size() <= limit) {
    if (dir >= 0 && ((graph_.moves(at) >> dir) & 1U) != 0) {
      const Node next = graph_.neighbour(at, dir);
      const Cost step = graph_.enterCost(next, dir);
      const Cost rest = cost_to_goal(next);
      if (rest != kInfiniteCost && step + rest == here_cost) {
        at = next;
        here_cost = rest;
        path.push_back(at);
        if (stop(at, dir)) return;
        continue;
      }
    }
    const Cell here = graph_.cell(at);
    const double gx = goal_cell.x - here.x, gy = goal_cell.y - here.y;
    Cost best = kInfiniteCost;
    double best_pref = 0.0;
    int best_dir = -1;
    for (unsigned moves = graph_.moves(at); moves != 0; moves &= moves - 1) {
      const int d = std::countr_zero(moves);
      const Cost total = addCost(graph_.enterCost(graph_.neighbour(at, d), d),
                                 cost_to_goal(graph_.neighbour(at, d)));
      if (total == kInfiniteCost || total > best) continue;
      const double dx = GridGraph::kDx[static_cast<std::size_t>(d)];
      const double dy = GridGraph::kDy[static_cast<std::size_t>(d)];
      const double pref = d == dir ? -std::numeric_limits<double>::infinity()
                                   : -(dx * gx + dy * gy) * kInverseLength[d & 1];
      if (total < best || pref < best_pref) {
        best = total;
        best_pref = pref;
        best_dir = d;
      }
    }
    if (best_dir < 0) {
      path.clear();
      return;
    }
    at = graph_.neighbour(at, best_dir);
    dir = best_dir;
    here_cost = best - graph_.enterCost(at, best_dir);
    path.push_back(at);
    if (stop(at, dir)) return;
  }
  if (at != goal) path.clear();
}


enum class Algorithm { AStar, DStar, DStarLite };
std::string_view toString(Algorithm algorithm);
/// Parses "astar", "dstar" or "dstarlite"; false if the name is none of these.
bool parseAlgorithm(std::string_view name, Algorithm& out);
std::unique_ptr<Planner> makePlanner(Algorithm algorithm, const OccupancyGrid& grid,
                                     const PlannerOptions& options = {});

/// Checks a path the way a vehicle would drive it: consecutive cells 8-adjacent, every cell
/// passable, no corner cut. Returns the path cost, or kInfiniteCost if the path is invalid.
Cost pathCost(const GridGraph& graph, std::span<const Cell> path);

/// Direction index (0..7) of the move from `a` to the 8-adjacent cell `b`, or -1.
int directionOf(Cell a, Cell b);

}  // namespace agv::planner
