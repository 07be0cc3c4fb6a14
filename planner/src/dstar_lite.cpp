#include "agv/planner/dstar_lite.hpp"

#include <algorithm>

namespace agv::planner {

DStarLite::DStarLite(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options),
      g_(graph_.nodeCount(), kInfiniteCost),
      rhs_(graph_.nodeCount(), kInfiniteCost),
      open_(graph_.nodeCount()),
      deep_ties_(!options.canonical_path) {}

std::size_t DStarLite::memoryBytes() const {
  return graph_.nodeCount() * (2 * sizeof(Cost) + 1) + open_.memoryBytes() +
         touched_.capacity() * sizeof(Node);
}

void DStarLite::reset() {
  for (Node n : touched_) g_[n] = rhs_[n] = kInfiniteCost;
  touched_.clear();
  open_.clear();
  km_ = 0;
  initialised_ = false;
  deep_ties_ = !options().canonical_path;
}

Cost DStarLite::bestSuccessor(Node s) const {
  if (!graph_.passable(s)) return kInfiniteCost;
  Cost best = kInfiniteCost;
  for (int d = 0; d < GridGraph::kDirections; ++d) {
    const Node v = graph_.neighbour(s, d);
    if (g_[v] == kInfiniteCost || !graph_.passable(v) || !graph_.sameTerrain(s, v)) continue;
    if ((d & 1) != 0 && !graph_.diagonalClear(s, d)) continue;
    best = std::min(best, g_[v] + graph_.enterCost(v, d));
  }
  return best;
}

void DStarLite::onStartMoved(Node from) {
  // k_m grows by h(s_last, s_start); stored keys stay lower bounds of the true keys.
  if (initialised_) km_ += graph_.heuristic(from, startNode());
  start_x_ = graph_.paddedX(startNode());
  start_y_ = graph_.paddedY(startNode());
}

void DStarLite::onCostChanged(Node node) {
  if (!initialised_) return;
  if (deep_ties_) {
    deep_ties_ = false;
    open_.rekey([this](std::uint32_t s) { return keyOf(s); });
  }
  // Every arc whose cost depends on this cell starts at the cell or one of its 8 neighbours
  // (arcs into it, out of it, and the diagonals that pass its corner): recompute their rhs.
  const Node goal = goalNode();
  const auto refresh = [&](Node s) {
    if (s == goal) return;
    const Cost rhs = bestSuccessor(s);
    if (rhs == rhs_[s]) return;
    touch(s);
    rhs_[s] = rhs;
    updateVertex(s);
  };
  refresh(node);
  for (int d = 0; d < GridGraph::kDirections; ++d) refresh(graph_.neighbour(node, d));
}

bool DStarLite::search(Budget& budget) {
  const Node start = startNode();
  const Node goal = goalNode();
  start_x_ = graph_.paddedX(start);
  start_y_ = graph_.paddedY(start);
  if (!initialised_) {
    initialised_ = true;
    touch(goal);
    rhs_[goal] = 0;
    open_.insert(goal, keyOf(goal));
  }
  while (!open_.empty() && (open_.topKey() < keyOf(start) || rhs_[start] > g_[start])) {
    const Node u = open_.top();
    const HeapKey k_old = open_.topKey();
    const HeapKey k_new = keyOf(u);
    if (k_old < k_new) {
      open_.upsert(u, k_new);
      continue;
    }
    if (!budget.spend()) return false;
    if (g_[u] > rhs_[u]) {
      // Over-consistent: the cost-to-goal of u is now final; relax its predecessors.
      g_[u] = rhs_[u];
      open_.remove(u);
      const Cost gu = g_[u];
      const int ux = graph_.paddedX(u), uy = graph_.paddedY(u);
      for (int d = 0; d < GridGraph::kDirections; ++d) {
        const Node s = graph_.neighbour(u, d);
        if (s == goal || !graph_.passable(s) || !graph_.sameTerrain(u, s)) continue;
        if ((d & 1) != 0 && !graph_.diagonalClear(u, d)) continue;
        const Cost via = gu + graph_.enterCost(u, d);
        if (via < rhs_[s]) {
          touch(s);
          rhs_[s] = via;
          updateVertexAt(s, ux + GridGraph::kDx[static_cast<std::size_t>(d)],
                         uy + GridGraph::kDy[static_cast<std::size_t>(d)]);
        }
      }
    } else {
      // Under-consistent: u got more expensive; predecessors that went through it look again.
      const Cost g_old = g_[u];
      g_[u] = kInfiniteCost;
      const bool u_open = graph_.passable(u);
      for (int d = 0; d < GridGraph::kDirections; ++d) {
        const Node s = graph_.neighbour(u, d);
        if (s == goal || rhs_[s] == kInfiniteCost) continue;
        Cost arc = kInfiniteCost;
        if (u_open && graph_.passable(s) && graph_.sameTerrain(u, s) && ((d & 1) == 0 || graph_.diagonalClear(u, d))) {
          arc = graph_.enterCost(u, d);
        }
        if (rhs_[s] == addCost(arc, g_old)) {
          rhs_[s] = bestSuccessor(s);
          updateVertex(s);
        }
      }
      if (u != goal) rhs_[u] = bestSuccessor(u);
      updateVertex(u);
    }
  }
  return true;
}

}  // namespace agv::planner
