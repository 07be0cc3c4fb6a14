#pragma once

#include <cstdint>
#include <vector>

#include "agv/planner/indexed_heap.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner {

/// A* from scratch on every call: the reference the incremental planners are checked against.
///
/// Searches backwards, from the goal towards the start, with the octile heuristic to the start,
/// so that it computes cost-to-goal like D* and D* Lite. Among equal f it expands the state nearer
/// the start first (fewer expansions), or with canonical_path the one nearer the goal, which settles
/// every optimal state so that the canonical path is the same as the other planners'. Per-call
/// set-up is O(1): state is stamped with a search generation instead of being cleared. The open
/// list is an indexed heap with decrease-key, shared with D* Lite.
class AStar final : public Planner {
 public:
  AStar(const OccupancyGrid& grid, const PlannerOptions& options = {});
  std::string_view name() const override { return "astar"; }
  std::size_t memoryBytes() const override;

 protected:
  void reset() override {}
  void onCostChanged(Node) override {}
  bool search(Budget& budget) override;
  Cost costToGoal(Node node) const override;
  std::vector<Node> nativePath() const override;
  std::vector<Node> canonicalPath(int previous_direction) const override {
    return descend(previous_direction, [this](Node n) { return seen(n) ? state_[n].g : kInfiniteCost; });
  }

 private:
  static constexpr std::uint8_t kClosed = 0x80;
  static constexpr std::uint8_t kNoParent = 0x0F;

  /// Per-cell state in one 16-byte record, so that a neighbour costs one cache line.
  struct State {
    Cost g = kInfiniteCost;
    std::uint32_t stamp = 0;   ///< search generation that wrote this record
    std::uint8_t flags = kNoParent;  ///< kClosed | direction to the next state towards the goal
  };
  bool seen(Node n) const { return state_[n].stamp == generation_; }

  std::vector<State> state_;
  IndexedHeap open_;  ///< keyed [f; tie], decrease-key in place: no stale entries
  std::uint32_t generation_ = 0;
};

}  // namespace agv::planner
