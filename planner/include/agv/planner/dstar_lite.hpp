#pragma once

#include <algorithm>
#include <cstdint>
#include <span>
#include <vector>

#include "agv/planner/bucket_queue.hpp"
#include "agv/planner/key_heap.hpp"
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
/// State is dense: g and rhs (8 bytes each, side by side), a byte of marks and of the direction
/// rhs was taken from, a bit for the last path, a bit for the cells changed since it and a bit
/// for the heap's compaction per cell, the first search's queue (kept between goals, as A*
/// keeps its own) and, from the first re-plan on (from construction for a planner made for
/// re-planning), a heap entry (24 bytes, the start-move epoch it was keyed in) per open
/// state and per dead entry not yet dropped. The heap (4-ary) has no index by cell: a state that
/// becomes inconsistent, or whose min(g, rhs) falls while it is, gets a new entry; its old one
/// stays where it is and is skipped when it comes up (see live()). A rise keeps the entry,
/// re-keyed at the top. A new goal clears the marks only (a 512x512 map's 256 KiB), not the
/// states.
class DStarLite final : public Planner {
 public:
  DStarLite(const OccupancyGrid& grid, const PlannerOptions& options = {});
  std::string_view name() const override { return "dstarlite"; }
  std::size_t memoryBytes() const override;
  /// Entries in the heap, dead ones included (for tests and diagnostics).
  std::size_t openEntries() const { return open_.size(); }

 protected:
  void reset() override;
  void onStartMoved(Node from) override;
  void onCostChanged(Node node) override;
  void onCostsChanged(std::span<const Node> nodes, bool only_rose) override;
  bool search(Budget& budget) override;
  /// min(g, rhs): the loop of the optimized version may stop with the start over-consistent
  /// (rhs < g), its cost in rhs; every other state on an optimal path is consistent by then.
  Cost costToGoal(Node node) const override {
    const State st = stateOf(node);
    return std::min(st.g, st.rhs);
  }
  /// The canonical descent, or what is left of the last one: the descent from a cell depends
  /// only on the cost-to-goal, costs and moves of that cell's neighbours and on the direction it
  /// was entered from, so a start moved along the last path, with nothing changed next to the
  /// rest of it, gives that rest again (the common re-plan of a vehicle whose new obstacles lie
  /// off its way). Bit for bit the path a fresh descent returns.
  std::span<const Node> canonicalPath(int previous_direction) const override;

 private:
  HeapKey keyOf(Node s) const { return keyAt(s, graph_.paddedX(s), graph_.paddedY(s)); }
  /// CalculateKey(s) for s at padded coordinates (x, y), the start at (start_x_, start_y_).
  HeapKey keyAt(Node s, int x, int y) const {
    const State st = stateOf(s);
    const Cost m = std::min(st.g, st.rhs);
    if (m == kInfiniteCost) return {kInfiniteCost, kInfiniteCost};
    return {m + graph_.octile(start_x_, start_y_, x, y) + km_, deep_ties_ ? kInfiniteCost - 1 - m : m};
  }
  /// The cost-to-goal (min(g, rhs)) an entry was pushed with: k2 holds it in either tie order.
  Cost entryCost(const HeapKey& key) const { return deep_ties_ ? kInfiniteCost - 1 - key.k2 : key.k2; }
  /// An entry stands for its state while the state is inconsistent and its cost-to-goal is at
  /// least the one the entry was pushed with: its key is then a lower bound of the state's key
  /// (exact unless the start moved or that cost rose since), re-keyed when it reaches the top.
  /// A fall of that cost while inconsistent pushes a new entry, and the older, dearer ones are
  /// dead and skipped when they come up. Of several live entries of one state, the first to
  /// reach the top with the exact key expands the state, which makes it consistent (the others
  /// die) or raises its cost (they are re-keyed, or die when it falls again).
  bool live(const KeyHeap::Entry& e) const {
    const State st = stateOf(e.id);
    return st.g != st.rhs && entryCost(e.key) <= std::min(st.g, st.rhs);
  }
  /// UpdateVertex's insert: a state that became inconsistent, or whose cost-to-goal fell while
  /// inconsistent, needs a new entry (its old ones, if any, are dead now); one whose cost rose
  /// keeps its entry, a lower bound. The paper's removal of a consistent state is left to live().
  struct State;
  static bool needsEntry(const State& before, const State& after);
  void updateVertex(Node s, const State& before);
  /// keyOf(start): its heuristic to itself is 0 (no division for its coordinates).
  HeapKey startKey(const State& st) const {
    const Cost m = std::min(st.g, st.rhs);
    if (m == kInfiniteCost) return {kInfiniteCost, kInfiniteCost};
    return {m + km_, deep_ties_ ? kInfiniteCost - 1 - m : m};
  }
  /// The first search after a new goal, while every state is over-consistent and keys only
  /// grow: A* on a BucketQueue, which leaves g and rhs as D* Lite's own loop would. A search cut
  /// short by its budget resumes here. Once the start or a cost changes, the states still open
  /// go to the heap for the incremental searches (handOver): a goal planned for once and never
  /// re-planned (a query) never builds the heap.
  bool firstSearch(Budget& budget);
  void handOver();
  /// What a cost change needs first: the first search's open states in the heap, the heap in
  /// the paper's tie order.
  void prepareForCostChange();
  /// rhs(s) recomputed after a cost change next to s, and s queued if it became inconsistent.
  void refresh(Node s);
  std::vector<Node> refreshed_;  ///< onCostsChanged's cells recomputed (kept for its capacity)
  /// min over successors s' of c(s, s') + g(s'), and the direction of an s' that gives it in
  /// `from` (left as it is if none does).
  Cost bestSuccessor(Node s, int& from) const;
  Cost bestSuccessor(Node s) const {
    int from = 0;
    return bestSuccessor(s, from);
  }
  /// A state as the search sees it: a new one (its mark says so) is infinite, whatever its
  /// memory still holds from before the reset.
  State stateOf(Node s) const;
  Cost g(Node s) const { return stateOf(s).g; }
  Cost rhs(Node s) const { return stateOf(s).rhs; }
  /// A state whose g or rhs is about to be set: a new one is made infinite first, and marked.
  void touch(Node s) {
    if (mark(s) == kNewMark) {
      setMark(s, kTouchedMark);
      state_[s] = State{};
    }
  }
  /// The cost-to-goal or the cost of `s` changed: the kept path may no longer be the descent
  /// where it passes next to `s`.
  void changed(Node s) {
    if (path_.empty() || bit(dirty_bits_, s)) return;  // listed once, however often it changes
    if (dirty_.size() < kMaxDirty) {
      setBit(dirty_bits_, s, true);
      dirty_.push_back(s);
    } else {
      forgetPath();
    }
  }
  void clearDirty() const {
    for (Node s : dirty_) setBit(dirty_bits_, s, false);
    dirty_.clear();
  }
  void forgetPath() const;
  /// The last index (from `from` on) of the kept path next to (or on) a cell in dirty_; npos if
  /// none, the path's size if too many to say.
  std::size_t lastTouchedIndex(std::size_t from) const;
  static bool bit(const std::vector<std::uint64_t>& bits, Node n) { return (bits[n >> 6] >> (n & 63U)) & 1U; }
  static void setBit(std::vector<std::uint64_t>& bits, Node n, bool on) {
    if (on) {
      bits[n >> 6] |= std::uint64_t{1} << (n & 63U);
    } else {
      bits[n >> 6] &= ~(std::uint64_t{1} << (n & 63U));
    }
  }
  bool onPath(Node n) const { return bit(on_path_, n); }
  void setOnPath(Node n, bool on) const { setBit(on_path_, n, on); }

  /// g and rhs side by side: a search reads both of a cell at once, one cache line. Valid only
  /// where the cell's mark is not new (see stateOf).
  struct State {
    Cost g = kInfiniteCost;
    Cost rhs = kInfiniteCost;
  };
  std::vector<State> state_;
  KeyHeap open_;
  /// A search starts by rebuilding the heap with its live entries only if it holds more than
  /// this (dead entries pile up beyond the start's key, where no search goes): twice its size
  /// after the last rebuild or hand-over, and at least kMinCompaction.
  static constexpr std::size_t kMinCompaction = 4096;
  static constexpr std::size_t kReservedEntries = 4096;  ///< made for re-planning: reserved at construction
  std::size_t compact_at_ = kMinCompaction;
  /// A cell in a byte (a 512x512 map's in 256 KiB; packed 2 bits a cell took 1.5 % longer on
  /// maze512 for their shifts): new since the reset (g and rhs infinite,
  /// whatever state_ holds), open or closed in the first search, or touched by the incremental
  /// searches after it. The first search tells most neighbours apart without reading their
  /// 16-byte state, and reset() clears the marks only (no list of touched states, no state
  /// written back).
  static constexpr unsigned kNewMark = 0;
  static constexpr unsigned kOpenMark = 1;
  static constexpr unsigned kClosedMark = 2;
  static constexpr unsigned kTouchedMark = 3;
  static constexpr unsigned kMarkMask = 3;
  unsigned mark(Node n) const { return marks_[n] & kMarkMask; }
  void setMark(Node n, unsigned m) { marks_[n] = static_cast<std::uint8_t>((marks_[n] & ~kMarkMask) | m); }
  /// The rest of a cell's byte: the direction of the successor its rhs was taken from, kept
  /// wherever rhs is set, so that a rise of that successor's g finds the cells that depend on
  /// it without reading the others' state (nor recomputing a cell whose rhs another successor
  /// gives as well). Valid where the mark is not new and rhs is finite, but at the goal (rhs 0,
  /// taken from no successor).
  unsigned rhsFrom(Node n) const { return static_cast<unsigned>(marks_[n]) >> 2; }
  void setRhsFrom(Node n, int d) { setMarkAndFrom(n, mark(n), d); }
  void setMarkAndFrom(Node n, unsigned m, int d) { marks_[n] = static_cast<std::uint8_t>(m | static_cast<unsigned>(d) << 2); }
  std::vector<std::uint8_t> marks_;
  BucketQueue first_;           ///< open list of firstSearch(), while first_phase_
  bool first_phase_ = false;    ///< the first search is under way in first_, or done and not handed over
  bool first_done_ = false;     ///< ... done (the start's cost final)
  Cost first_optimal_ = kInfiniteCost;  ///< paper order: the start's cost once final
  Cost km_ = 0;
  /// Counts the start's moves (and goals): an entry tagged with the present one was keyed for
  /// this start and k_m, so that its key is exact while its state's cost-to-goal is the one it
  /// was pushed with, and the search need not key it again.
  std::uint32_t epoch_ = 0;
  /// The last canonical path (from the then start to the goal), a bit per cell of it, and the
  /// direction its descent started with; the cells changed since (bounded: past it, the path is
  /// forgotten and the next one descended afresh).
  static constexpr std::size_t kMaxDirty = 4096;
  mutable std::vector<Node> path_;
  mutable std::vector<Node> descent_;  ///< a splice's descent (kept for its capacity)
  mutable std::vector<std::uint64_t> on_path_;
  mutable int path_direction_ = -1;
  mutable std::vector<Node> dirty_;
  mutable std::vector<std::uint64_t> dirty_bits_;  ///< a bit per cell: in dirty_
  /// A bit per cell, while a compaction runs (an entry of it kept) or onCostsChanged (recomputed).
  std::vector<std::uint64_t> kept_bits_;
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

inline DStarLite::State DStarLite::stateOf(Node s) const { return mark(s) == kNewMark ? State{} : state_[s]; }

inline bool DStarLite::needsEntry(const State& before, const State& after) {
  return after.g != after.rhs &&
         (before.g == before.rhs || std::min(after.g, after.rhs) < std::min(before.g, before.rhs));
}

inline void DStarLite::updateVertex(Node s, const State& before) {
  if (needsEntry(before, state_[s])) open_.push(s, keyOf(s), epoch_);
}

}  // namespace agv::planner
