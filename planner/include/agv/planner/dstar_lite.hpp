#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "agv/planner/indexed_heap.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner {

/// D* Lite (Koenig & Likhachev 2002), the optimized version with the key modifier k_m: the fast
/// default planner. It searches backwards from the goal; after cost changes or a start move only
/// the states whose cost-to-goal is affected are re-expanded.
///
/// Without canonical_path, the search before the first cost change breaks ties towards the start,
/// as A* does; see deep_ties_.
///
/// State is dense: g and rhs (8 bytes each) and a heap position (4 bytes) per cell, plus one heap
/// entry (24 bytes) per open state. Cells touched by a search are remembered so that a new goal
/// costs time proportional to the previous search, not to the map.
class DStarLite final : public Planner {
 public:
  DStarLite(const OccupancyGrid& grid, const PlannerOptions& options = {});
  std::string_view name() const override { return "dstarlite"; }
  std::size_t memoryBytes() const override;

 protected:
  void reset() override;
  void onStartMoved(Node from) override;
  void onCostChanged(Node node) override;
  bool search(Budget& budget) override;
  /// min(g, rhs): the loop of the optimized version may stop with the start over-consistent
  /// (rhs < g), its cost in rhs; every other state on an optimal path is consistent by then.
  Cost costToGoal(Node node) const override { return std::min(g_[node], rhs_[node]); }

 private:
  HeapKey keyOf(Node s) const { return keyAt(s, graph_.paddedX(s), graph_.paddedY(s)); }
  /// CalculateKey(s) for s at padded coordinates (x, y), the start at (start_x_, start_y_).
  HeapKey keyAt(Node s, int x, int y) const {
    const Cost m = std::min(g_[s], rhs_[s]);
    if (m == kInfiniteCost) return {kInfiniteCost, kInfiniteCost};
    return {m + graph_.octile(start_x_, start_y_, x, y) + km_, deep_ties_ ? kInfiniteCost - 1 - m : m};
  }
  void updateVertex(Node s) { updateVertexAt(s, graph_.paddedX(s), graph_.paddedY(s)); }
  void updateVertexAt(Node s, int x, int y) {
    if (g_[s] != rhs_[s]) {
      open_.upsert(s, keyAt(s, x, y));
    } else if (open_.contains(s)) {
      open_.remove(s);
    }
  }
  /// min over successors s' of c(s, s') + g(s').
  Cost bestSuccessor(Node s) const;
  void touch(Node s) {
    if (g_[s] == kInfiniteCost && rhs_[s] == kInfiniteCost) touched_.push_back(s);
  }

  std::vector<Cost> g_;
  std::vector<Cost> rhs_;
  IndexedHeap open_;
  std::vector<Node> touched_;
  Cost km_ = 0;
  /// While no cost has changed since the goal was set, every state is over-consistent and, as in
  /// A*, any tie-break among equal k1 is exact: break ties towards the start (larger g first),
  /// which expands far fewer states. The first cost change re-keys the queue to the paper's
  /// [k1; min(g, rhs)] order, which the incremental searches need. Off with canonical_path, whose
  /// descent needs every optimal state settled.
  bool deep_ties_ = false;
  int start_x_ = 0;  ///< padded coordinates of the start, cached for the keys
  int start_y_ = 0;
  bool initialised_ = false;
};

}  // namespace agv::planner
