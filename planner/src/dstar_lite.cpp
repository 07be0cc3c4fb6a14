#include "agv/planner/dstar_lite.hpp"

#include <algorithm>
#include <bit>
#include <cassert>
#include <limits>

namespace agv::planner {

DStarLite::DStarLite(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options),
      state_(graph_.nodeCount()),
      marks_(graph_.nodeCount(), 0),
      first_(2 * graph_.maxMoveCost()),
      on_path_((graph_.nodeCount() + 63) / 64, 0),
      dirty_bits_((graph_.nodeCount() + 63) / 64, 0),
      kept_bits_((graph_.nodeCount() + 63) / 64, 0),
      deep_ties_(!options.canonical_path) {
  if (options.replanning) open_.reserve(kReservedEntries);
}

std::size_t DStarLite::memoryBytes() const {
  return graph_.nodeCount() * (2 * sizeof(Cost) + 2) + marks_.size() + open_.memoryBytes() + first_.memoryBytes() +
         (on_path_.size() + dirty_bits_.size() + kept_bits_.size()) * sizeof(std::uint64_t) + (path_.capacity() + descent_.capacity() + dirty_.capacity() + refreshed_.capacity()) * sizeof(Node);
}

void DStarLite::reset() {
  // Every state new again: the marks say so (stateOf), the states themselves are left as they
  // are and made infinite when next touched.
  std::fill(marks_.begin(), marks_.end(), std::uint8_t{0});
  forgetPath();
  open_.clear();
  first_.clear();  // its entries' memory kept for the next goal, as A* keeps its own
  first_phase_ = false;
  first_done_ = false;
  km_ = 0;
  ++epoch_;
  initialised_ = false;
  deep_ties_ = !options().canonical_path;
}

void DStarLite::forgetPath() const {
  for (Node n : path_) setOnPath(n, false);
  path_.clear();
  clearDirty();
}

std::size_t DStarLite::lastTouchedIndex(std::size_t from) const {
  // The last index of the kept path (from `from` on) next to a changed cell, or npos if none.
  constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
  std::size_t last = kNone;
  int hits = 0;
  const auto see = [&](Node q) {
    if (!onPath(q)) return true;
    if (++hits > 64) return false;  // changed all along: descend afresh
    const auto at = std::find(path_.begin() + static_cast<std::ptrdiff_t>(from), path_.end(), q);
    if (at != path_.end()) {
      const auto i = static_cast<std::size_t>(at - path_.begin());
      last = last == kNone ? i : std::max(last, i);
    }
    return true;
  };
  for (Node s : dirty_) {
    if (!see(s)) return path_.size();
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      if (!see(graph_.neighbour(s, d))) return path_.size();
    }
  }
  return last;
}

std::span<const GridGraph::Node> DStarLite::canonicalPath(int previous_direction) const {
  constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
  const Node start = startNode();
  const auto costToGoalOf = [this](Node n) { return costToGoal(n); };
  // Where the start is on the kept path, entered from the direction the descent would be given.
  std::size_t k = path_.size();
  for (std::size_t i = 0; i < path_.size(); ++i) {
    if (path_[i] != start) continue;
    const int entered = i == 0 ? path_direction_ : directionOf(graph_.cell(path_[i - 1]), graph_.cell(path_[i]));
    if (entered == previous_direction) k = i;
    break;
  }
  std::vector<Node>& fresh = descent_;  // its memory kept from call to call
  fresh.clear();
  if (k < path_.size()) {
    for (std::size_t i = 0; i < k; ++i) setOnPath(path_[i], false);  // behind the start now
    const std::size_t last = lastTouchedIndex(k);
    if (last == kNone) {  // nothing next to the rest changed: the rest is the descent
      path_.erase(path_.begin(), path_.begin() + static_cast<std::ptrdiff_t>(k));
      path_direction_ = previous_direction;
      clearDirty();
      return path_;
    }
    if (last + 1 < path_.size()) {
      // Changed up to `last`: descend afresh until the descent enters a cell of the kept path
      // beyond it the way the kept path does; from there on the two are the same.
      std::size_t joined = kNone, next = last + 1;
      descend(fresh, previous_direction, costToGoalOf, [&](Node at, int dir) {
        if (!onPath(at)) return false;
        const auto it = std::find(path_.begin() + static_cast<std::ptrdiff_t>(next), path_.end(), at);
        if (it == path_.end()) return false;
        const auto m = static_cast<std::size_t>(it - path_.begin());
        next = m;
        if (graph_.neighbour(path_[m - 1], dir) != at) return false;  // entered another way
        joined = m;
        return true;
      });
      if (joined != kNone) {
        // Spliced: only the cells of the replaced stretch change their bit, not the whole path's.
        // The descent (which ends at path_[joined]) takes the place of path_[0..joined].
        for (std::size_t i = k; i <= joined; ++i) setOnPath(path_[i], false);
        for (Node n : fresh) setOnPath(n, true);
        path_.erase(path_.begin(), path_.begin() + static_cast<std::ptrdiff_t>(joined + 1));
        path_.insert(path_.begin(), fresh.begin(), fresh.end());
        path_direction_ = previous_direction;
        clearDirty();
        return path_;
      }
    }
  }
  forgetPath();
  if (fresh.empty()) {
    descend(path_, previous_direction, costToGoalOf);
  } else {
    path_.swap(fresh);  // the descent that did not rejoin went all the way
  }
  for (Node n : path_) setOnPath(n, true);
  path_direction_ = previous_direction;
  return path_;
}

Cost DStarLite::bestSuccessor(Node s, int& from) const {
  Cost best = kInfiniteCost;  // no moves out of a blocked cell
  for (unsigned moves = graph_.moves(s); moves != 0; moves &= moves - 1) {
    const int d = std::countr_zero(moves);
    const Node v = graph_.neighbour(s, d);
    const Cost gv = g(v);
    if (gv == kInfiniteCost) continue;
    const Cost total = gv + graph_.enterCost(v, d);
    if (total < best) {
      best = total;
      from = d;
    }
  }
  return best;
}

void DStarLite::onStartMoved(Node from) {
  // k_m grows by h(s_last, s_start); stored keys stay lower bounds of the true keys.
  if (initialised_) km_ += graph_.heuristic(from, startNode());
  ++epoch_;
  start_x_ = graph_.paddedX(startNode());
  start_y_ = graph_.paddedY(startNode());
  if (first_phase_) handOver();  // its f values are for the old start
}

void DStarLite::prepareForCostChange() {
  if (first_phase_) handOver();
  if (deep_ties_) {
    // The dead entries go while their keys can still be read the old way; the live ones are
    // keyed the paper's way: k1 is the same in both, k2 the cost-to-goal itself.
    open_.rebuild([this](KeyHeap::Entry& e) {
      if (!live(e)) return false;
      e.key = keyOf(e.id);
      e.key.k2 = entryCost(e.key);
      e.tag = epoch_;
      return true;
    });
    deep_ties_ = false;
  }
}

void DStarLite::refresh(Node s) {
  if (s == goalNode()) return;
  int from = 0;
  const Cost best = bestSuccessor(s, from);
  if (best == rhs(s)) {
    // The same cost, maybe from another successor now (the old one's arc dearer, a tie).
    if (best != kInfiniteCost) setRhsFrom(s, from);
    return;
  }
  touch(s);
  const State before = state_[s];
  state_[s].rhs = best;
  setRhsFrom(s, from);
  if (std::min(before.g, before.rhs) != std::min(before.g, best)) changed(s);
  updateVertex(s, before);
}

void DStarLite::onCostChanged(Node node) { onCostsChanged(std::span<const Node>(&node, 1), false); }

void DStarLite::onCostsChanged(std::span<const Node> nodes, bool only_rose) {
  if (!initialised_) return;
  prepareForCostChange();
  // Every arc whose cost depends on a changed cell starts at the cell or one of its 8
  // neighbours (arcs into it, out of it, and the diagonals that pass its corner): recompute
  // their rhs, with every cost already in. The cells next to several changed ones (a wall's,
  // seen at once) are recomputed once, the compaction's bits marking those done.
  std::vector<Node>& done = refreshed_;
  done.clear();
  const auto once = [&](Node s) {
    if (bit(kept_bits_, s)) return;
    setBit(kept_bits_, s, true);
    done.push_back(s);
    refresh(s);
  };
  for (const Node node : nodes) {
    changed(node);
    once(node);
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      const Node s = graph_.neighbour(node, d);
      if (only_rose) {
        // No move got cheaper: a neighbour's rhs changes only if the move it was taken from
        // did, one that goes through the changed cell. A cell with no finite rhs keeps it.
        if (mark(s) == kNewMark || state_[s].rhs == kInfiniteCost) continue;
        if (((GridGraph::movesThrough(GridGraph::opposite(d)) >> rhsFrom(s)) & 1U) == 0) continue;
      }
      once(s);
    }
  }
  for (const Node s : done) setBit(kept_bits_, s, false);
}

void DStarLite::handOver() {
  // The states still open (rhs set, g infinite) go to the heap, each once (their mark says so
  // after the first), keyed as D* Lite keys them now (the start and k_m may have moved since
  // they were pushed). The queue's slots are read in memory order: a free one holds a state
  // popped, closed since (the first search never opens a closed state again).
  first_.forEachSlot([this](Node s) {
    if (mark(s) != kOpenMark) return;
    setMark(s, kTouchedMark);
    open_.appendUnordered(s, keyOf(s), epoch_);
  });
  open_.heapify();
  compact_at_ = std::max(kMinCompaction, 2 * open_.size());
  // Its entries are dead now. Keep up to a byte per cell of them for the next goal (no
  // re-growing); give back what a long search took beyond that.
  if (first_.memoryBytes() > graph_.nodeCount()) {
    first_.release();
  } else {
    first_.clear();
  }
  first_phase_ = false;
  first_done_ = false;
}

bool DStarLite::firstSearch(Budget& budget) {
  const Node start = startNode();
  while (!first_.empty()) {
    if (first_optimal_ != kInfiniteCost && first_.minF() > first_optimal_) break;
    const Cost f = first_.minF();
    const Node u = first_.pop();
    if (mark(u) == kClosedMark) continue;  // an older entry of a state whose rhs dropped since
    if (!budget.spend()) {
      first_.push(u, f);  // back on top of its run: the next call resumes with it
      return false;
    }
    // Over-consistent: the cost-to-goal of u is final; relax its predecessors (the cells u can
    // move to: moves are symmetric). Closed ones already have their final cost.
    setMark(u, kClosedMark);
    const Cost gu = state_[u].g = state_[u].rhs;
    const int ux = graph_.paddedX(u), uy = graph_.paddedY(u);
    for (unsigned moves = graph_.moves(u); moves != 0; moves &= moves - 1) {
      const int d = std::countr_zero(moves);
      const Node s = graph_.neighbour(u, d);
      const unsigned m = mark(s);
      if (m == kClosedMark) continue;
      const Cost via = gu + graph_.enterCost(u, d);
      if (m == kOpenMark) {
        if (via >= state_[s].rhs) continue;
        state_[s].rhs = via;
        setRhsFrom(s, GridGraph::opposite(d));
      } else {  // first seen: no need to read its state, all infinite since the reset
        setMarkAndFrom(s, kOpenMark, GridGraph::opposite(d));
        state_[s] = {kInfiniteCost, via};
      }
      const int sx = ux + GridGraph::kDx[static_cast<std::size_t>(d)];
      const int sy = uy + GridGraph::kDy[static_cast<std::size_t>(d)];
      first_.push(s, via + graph_.octile(start_x_, start_y_, sx, sy));
    }
    if (u == start) {
      if (deep_ties_) break;  // ties broken towards the start: nothing else of its f comes first
      first_optimal_ = gu;   // the paper's order: settle the rest of the start's f first
    }
  }
  first_done_ = true;  // handed over when the start or a cost changes
  return true;
}

bool DStarLite::search(Budget& budget) {
  const Node start = startNode();
  const Node goal = goalNode();
  start_x_ = graph_.paddedX(start);
  start_y_ = graph_.paddedY(start);
  if (!initialised_) {
    initialised_ = true;
    first_phase_ = true;
    first_optimal_ = kInfiniteCost;
    setMark(goal, kOpenMark);  // every other mark new since the reset
    state_[goal] = {kInfiniteCost, 0};
    first_.clear();
    first_.push(goal, graph_.heuristic(goal, start));
  }
  if (first_phase_) return first_done_ || firstSearch(budget);
  if (open_.size() > compact_at_) {
    // Dead entries pile up where no search goes, and so do the live ones of a state whose
    // cost-to-goal falls and rises again and again out there (each fall pushes one, each rise
    // keeps them all, lower bounds): keep one live entry a state, any one is a lower bound.
    open_.rebuild([this](const KeyHeap::Entry& e) {
      if (!live(e) || bit(kept_bits_, e.id)) return false;
      setBit(kept_bits_, e.id, true);
      return true;
    });
    open_.forEach([this](const KeyHeap::Entry& e) { setBit(kept_bits_, e.id, false); });
    compact_at_ = std::max(kMinCompaction, 2 * open_.size());
  }
  // The top's entry is given up once its state is being expanded; the first entry pushed after
  // takes its place (one sift instead of two).
  bool top_given_up = false;
  const auto enqueue = [&](Node s, HeapKey key) {
    if (top_given_up) {
      open_.replaceTop(s, key, epoch_);
      top_given_up = false;
    } else {
      open_.push(s, key, epoch_);
    }
  };
  while (!open_.empty()) {
    const KeyHeap::Entry top = open_.top();
    if (!live(top)) {
      open_.pop();
      continue;
    }
    const State at_start = stateOf(start);
    if (!(top.key < startKey(at_start) || at_start.rhs > at_start.g)) break;
    const Node u = top.id;
    // Keyed for this start and k_m at the cost-to-goal it still has: exact. Otherwise keyed
    // before the start moved or its cost rose, a lower bound, and keyed again.
    const State su = state_[u];
    const bool exact = top.tag == epoch_ && entryCost(top.key) == std::min(su.g, su.rhs);
    assert((!exact || !(top.key < keyOf(u))) && "an entry of this epoch at its cost is exact");
    if (!exact) {
      const HeapKey k_new = keyOf(u);
      if (top.key < k_new) {
        open_.replaceTop(u, k_new, epoch_);
        continue;
      }
    }
    if (!budget.spend()) return false;
    top_given_up = true;
    if (state_[u].g > state_[u].rhs) {
      // Over-consistent: the cost-to-goal of u is now final (min(g, rhs) was rhs already: the
      // descent sees no change); relax its predecessors.
      state_[u].g = state_[u].rhs;
      const Cost gu = state_[u].g;
      const int ux = graph_.paddedX(u), uy = graph_.paddedY(u);
      // Moves are symmetric: the predecessors of u are the cells u can move to.
      for (unsigned moves = graph_.moves(u); moves != 0; moves &= moves - 1) {
        const int d = std::countr_zero(moves);
        const Node s = graph_.neighbour(u, d);
        if (s == goal) continue;
        const Cost via = gu + graph_.enterCost(u, d);
        const State before = stateOf(s);
        if (via < before.rhs) {
          touch(s);
          if (via < before.g) changed(s);  // its cost-to-goal falls
          state_[s].rhs = via;
          setRhsFrom(s, GridGraph::opposite(d));
          if (needsEntry(before, state_[s])) {
            enqueue(s, keyAt(s, ux + GridGraph::kDx[static_cast<std::size_t>(d)],
                             uy + GridGraph::kDy[static_cast<std::size_t>(d)]));
          }
        }
      }
    } else {
      // Under-consistent: u got more expensive; predecessors that went through it look again.
      const Cost g_old = state_[u].g;
      changed(u);
      state_[u].g = kInfiniteCost;
      const unsigned moves = graph_.moves(u);
      for (int d = 0; d < GridGraph::kDirections; ++d) {
        // Only a predecessor whose rhs came from u looks again: another that u ties with keeps
        // its cost from the other successor, whose g did not change.
        const Node s = graph_.neighbour(u, d);
        if (mark(s) == kNewMark || rhsFrom(s) != static_cast<unsigned>(GridGraph::opposite(d)) || s == goal) continue;
        if (state_[s].rhs == kInfiniteCost) continue;
        const Cost arc = (moves >> d) & 1U ? graph_.enterCost(u, d) : kInfiniteCost;
        assert(state_[s].rhs == addCost(arc, g_old) && "rhs comes from the successor it says");
        if (state_[s].rhs == addCost(arc, g_old)) {
          const State before = state_[s];
          int from = 0;
          state_[s].rhs = bestSuccessor(s, from);
          setRhsFrom(s, from);
          // A consistent s keeps its cost-to-goal (g) until it comes up itself.
          if (std::min(before.g, before.rhs) != std::min(before.g, state_[s].rhs)) changed(s);
          if (needsEntry(before, state_[s])) enqueue(s, keyOf(s));
        }
      }
      // u's own rhs is a look-ahead over its successors, none of which changed: it stays (the
      // paper's test for u itself, rhs(u) = c(u, u) + g_old, fails without self-loops).
      assert((u == goal || state_[u].rhs == bestSuccessor(u)) && "rhs is the look-ahead of g");
      // u's entry was given up for this expansion: a new one if it is still inconsistent.
      if (state_[u].g != state_[u].rhs) enqueue(u, keyOf(u));
    }
    if (top_given_up) {
      open_.pop();
      top_given_up = false;
    }
  }
  return true;
}

}  // namespace agv::planner
