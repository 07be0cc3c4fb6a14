#pragma once

#include <cstdint>
#include <vector>

#include "agv/planner/bucket_queue.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner {

/// A* from scratch on every call: the reference the incremental planners are checked against.
///
/// Searches backwards, from the goal towards the start, with the octile heuristic to the start,
/// so that it computes cost-to-goal like D* and D* Lite. Per-call set-up is O(1): state is stamped
/// with a search generation instead of being cleared.
///
/// Made for speed. The open list is a BucketQueue on the exact f: O(1) push and pop; a state
/// whose cost drops is pushed again and its older entry skipped when it comes up (by then
/// closed). Among equal f the state pushed last is expanded first: deeper first, the fewest
/// expansions on open ground. With canonical_path the search goes on until every state of the
/// optimal f is closed, so that the canonical path is the same as the other planners'.
/// What the neighbour loop reads for most neighbours (already closed, or seen in this search) is a
/// 2-byte tag per cell (generation, closed flag, parent direction), so that a 512x512 map's tags
/// fit in L2; the 8-byte cost is read only for open neighbours. The loop runs over the graph's
/// precomputed move mask.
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
  std::span<const Node> canonicalPath(int previous_direction) const override {
    descend(canonical_, previous_direction, [this](Node n) { return seen(n) ? g_[n] : kInfiniteCost; });
    return canonical_;
  }

 private:
  using Tag = std::uint16_t;
  static constexpr int kGenerationShift = 4;
  static constexpr Tag kClosed = 0x08;
  static constexpr Tag kDirection = 0x07;
  static constexpr std::uint32_t kGenerations = 1U << (16 - kGenerationShift);

  bool seen(Node n) const { return (tag_[n] >> kGenerationShift) == generation_; }
  bool closed(Node n) const { return seen(n) && (tag_[n] & kClosed) != 0; }

  /// Per cell: generation << 4 | kClosed | direction towards the goal (any at the goal itself).
  std::vector<Tag> tag_;
  std::vector<Cost> g_;  ///< cost to goal; valid where seen()
  BucketQueue open_;
  std::uint32_t generation_ = 0;
};

}  // namespace agv::planner
