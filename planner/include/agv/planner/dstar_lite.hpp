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
  HeapKey keyOf(Node s) const;
  void updateVertex(Node s);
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
  bool initialised_ = false;
};

}  // namespace agv::planner
