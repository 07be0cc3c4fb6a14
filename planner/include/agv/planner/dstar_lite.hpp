#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "agv/planner/bucket_queue.hpp"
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
/// The first search after a new goal runs as A* does (see firstSearch), at A*'s speed.
///
/// State is dense: g and rhs (8 bytes each, side by side) and a heap position (4 bytes) per cell, plus one heap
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
  Cost costToGoal(Node node) const override { return std::min(state_[node].g, state_[node].rhs); }
  std::vector<Node> canonicalPath(int previous_direction) const override {
    return descend(previous_direction, [this](Node n) { return std::min(state_[n].g, state_[n].rhs); });
  }

 private:
  HeapKey keyOf(Node s) const { return keyAt(s, graph_.paddedX(s), graph_.paddedY(s)); }
  /// CalculateKey(s) for s at padded coordinates (x, y), the start at (start_x_, start_y_).
  HeapKey keyAt(Node s, int x, int y) const {
    const Cost m = std::min(state_[s].g, state_[s].rhs);
    if (m == kInfiniteCost) return {kInfiniteCost, kInfiniteCost};
    return {m + graph_.octile(start_x_, start_y_, x, y) + km_, deep_ties_ ? kInfiniteCost - 1 - m : m};
  }
  void updateVertex(Node s) { updateVertexAt(s, graph_.paddedX(s), graph_.paddedY(s)); }
  void updateVertexAt(Node s, int x, int y) {
    if (state_[s].g != state_[s].rhs) {
      open_.upsert(s, keyAt(s, x, y));
    } else if (open_.contains(s)) {
      open_.remove(s);
    }
  }
  /// The first search after a new goal, while every state is over-consistent and keys only
  /// grow: A* on a BucketQueue, which leaves g and rhs as D* Lite's own loop would. A search cut
  /// short by its budget resumes here. When it ends, or the start or a cost changes first, the
  /// states still open go to the heap for the incremental searches (handOver).
  bool firstSearch(Budget& budget);
  void handOver();
  /// min over successors s' of c(s, s') + g(s').
  Cost bestSuccessor(Node s) const;
  void touch(Node s) {
    if (state_[s].g == kInfiniteCost && state_[s].rhs == kInfiniteCost) touched_.push_back(s);
  }

  /// g and rhs side by side: a search reads both of a cell at once, one cache line.
  struct State {
    Cost g = kInfiniteCost;
    Cost rhs = kInfiniteCost;
  };
  std::vector<State> state_;
  IndexedHeap open_;
  /// The first search's view of a cell in 2 bits (a 512x512 map's in 64 KiB): new since the
  /// reset (g and rhs infinite), open, or closed. Most neighbours are then told apart without
  /// reading their 16-byte state.
  static constexpr unsigned kOpenMark = 1;
  static constexpr unsigned kClosedMark = 2;
  unsigned mark(Node n) const { return (marks_[n >> 2] >> ((n & 3U) * 2)) & 3U; }
  void setMark(Node n, unsigned m) {
    std::uint8_t& byte = marks_[n >> 2];
    const unsigned shift = (n & 3U) * 2;
    byte = static_cast<std::uint8_t>((byte & ~(3U << shift)) | (m << shift));
  }
  std::vector<std::uint8_t> marks_;
  BucketQueue first_;           ///< open list of firstSearch(), while first_phase_
  bool first_phase_ = false;    ///< the first search is under way in first_
  Cost first_optimal_ = kInfiniteCost;  ///< paper order: the start's cost once final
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
