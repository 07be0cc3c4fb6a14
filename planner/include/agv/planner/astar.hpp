#pragma once

#include <cstdint>
#include <vector>

#include "agv/planner/huge_page_allocator.hpp"
#include "agv/planner/indexed_heap.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner {

/// A* from scratch on every call: the reference the incremental planners are checked against.
///
/// Searches backwards, from the goal towards the start, with the octile heuristic to the start,
/// so that it computes cost-to-goal like D* and D* Lite. Per-call set-up is O(1): state is stamped
/// with a search generation instead of being cleared.
///
/// Made for speed. The open list is a bucket queue on the exact f: the heuristic is consistent, so
/// every open f lies within two moves' cost of the smallest one, and a ring of buckets (1/32 of a
/// cell wide) covering that window holds them; a bucket keeps its few distinct f values in order,
/// each with a stack of its states. Push and pop are O(1); a state whose cost drops is pushed
/// again and its older entry skipped when it comes up (it comes up after the newer one, by then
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

 private:
  using Tag = std::uint16_t;
  static constexpr int kGenerationShift = 4;
  static constexpr Tag kClosed = 0x08;
  static constexpr Tag kDirection = 0x07;
  static constexpr std::uint32_t kGenerations = 1U << (16 - kGenerationShift);

  static constexpr std::uint32_t kNone = 0xFFFFFFFF;
  static constexpr int kBucketShift = 25;  ///< bucket width 2^25 cost units: 1/30 of a cell

  /// An entry of the open list: a state, linked to the next entry of its run.
  struct Item {
    Node id;
    std::uint32_t next;
  };
  /// The entries of one exact f, a stack through Item::next.
  struct Run {
    Cost f;
    std::uint32_t head;
  };
  bool seen(Node n) const { return (tag_[n] >> kGenerationShift) == generation_; }
  bool closed(Node n) const { return seen(n) && (tag_[n] & kClosed) != 0; }
  void push(Node id, Cost f);
  /// The smallest f in the open list; the open list must not be empty.
  Cost minF();
  /// Takes an entry of the smallest f; the open list must not be empty.
  Node pop();

  /// Per cell: generation << 4 | kClosed | direction towards the goal (any at the goal itself).
  std::vector<Tag, HugePageAllocator<Tag>> tag_;
  std::vector<Cost, HugePageAllocator<Cost>> g_;  ///< cost to goal; valid where seen()
  std::vector<std::vector<Run>> buckets_;  ///< ring of buckets, runs in decreasing f
  std::size_t bucket_mask_ = 0;
  std::uint64_t cursor_ = 0;  ///< bucket number (f >> kBucketShift) of the smallest f
  std::vector<Item> items_;   ///< the entries of this search
  std::size_t queued_ = 0;    ///< entries in the open list, stale ones included
  std::uint32_t generation_ = 0;
};

}  // namespace agv::planner
