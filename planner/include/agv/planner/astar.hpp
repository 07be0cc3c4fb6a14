#pragma once

#include <cstdint>
#include <vector>

#include "agv/planner/planner.hpp"

namespace agv::planner {

/// A* from scratch on every call: the reference the incremental planners are checked against.
///
/// Searches backwards, from the goal towards the start, with the octile heuristic to the start,
/// so that it computes cost-to-goal like D* and D* Lite. Among equal f it expands the state nearer
/// the start first (fewer expansions), or with canonical_path the one nearer the goal, which settles
/// every optimal state so that the canonical path is the same as the other planners'. Per-call
/// set-up is O(1): state is stamped with a search generation instead of being cleared.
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

 private:
  struct OpenEntry {
    Cost f;
    Cost tie;
    Node node;
  };
  static constexpr std::uint8_t kClosed = 0x80;
  static constexpr std::uint8_t kNoParent = 0x0F;

  bool seen(Node n) const { return stamp_[n] == generation_; }
  void push(OpenEntry entry);
  OpenEntry pop();

  std::vector<Cost> g_;
  std::vector<std::uint32_t> stamp_;
  std::vector<std::uint8_t> flags_;  ///< kClosed | direction to the next state towards the goal
  std::vector<OpenEntry> open_;
  std::uint32_t generation_ = 0;
};

}  // namespace agv::planner
