#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "agv/planner/grid_graph.hpp"

namespace agv::planner {

/// A monotone priority queue for searches with a consistent heuristic, keyed on the exact f.
///
/// With a consistent heuristic every f pushed lies within `window` (two moves' cost) of the
/// smallest f in the queue, and the smallest f never decreases. A ring of buckets, each 1/30 of
/// a cell wide, covers that window; a bucket keeps its few distinct f values in order, each with
/// a stack of its entries. Push and pop are O(1). Among equal f the entry pushed last comes first
/// (deeper first). There is no decrease-key: a state whose cost drops is pushed again, and its
/// older entry, which comes up later, is the caller's to skip. A popped entry's slot is used
/// again: the memory is what the open list held at its largest. Not thread-safe.
class BucketQueue {
 public:
  using Id = std::uint32_t;

  /// `window`: the largest amount by which a pushed f may exceed the smallest f in the queue.
  explicit BucketQueue(Cost window = 0);

  bool empty() const { return size_ == 0; }
  /// Entries in the queue, stale ones included.
  std::size_t size() const { return size_; }
  void clear();
  /// clear(), and gives the entries' memory back.
  void release();
  /// `f` may not be smaller than the f of the last pop (any f before the first pop).
  void push(Id id, Cost f);
  /// The smallest f in the queue; the queue must not be empty.
  Cost minF();
  /// Removes and returns an entry of the smallest f; the queue must not be empty.
  Id pop();
  /// Calls `visit(id)` for every entry in the queue (duplicates included), in no set order.
  template <typename Visit>
  void forEach(Visit visit) const {
    for (const auto& runs : buckets_) {
      for (const Run& run : runs) {
        for (std::uint32_t at = run.head; at != kNone; at = items_[at].next) visit(items_[at].id);
      }
    }
  }
  /// Calls `visit(id)` for every slot in memory order: the entries in the queue and those popped
  /// since clear() whose slot is free (a caller that can tell them apart reads memory in order
  /// instead of following the buckets' links).
  template <typename Visit>
  void forEachSlot(Visit visit) const {
    for (const Item& item : items_) visit(item.id);
  }
  std::size_t memoryBytes() const;

 private:
  static constexpr std::uint32_t kNone = 0xFFFFFFFF;
  static constexpr int kBucketShift = 25;  ///< bucket width 2^25 cost units: 1/30 of a cell

  struct Item {  ///< an entry, linked to the next entry of its run
    Id id;
    std::uint32_t next;
  };
  struct Run {  ///< the entries of one exact f, a stack through Item::next
    Cost f;
    std::uint32_t head;
  };

  std::vector<std::vector<Run>> buckets_;  ///< ring of buckets, runs in decreasing f
  std::size_t mask_ = 0;
  /// Bucket number (f >> kBucketShift) at or below the smallest f; the last pop's.
  std::uint64_t cursor_ = std::numeric_limits<std::uint64_t>::max();
  /// An item for (id, next): a popped entry's slot if there is one, so that the items take
  /// as many slots as the queue ever held at once, not one a push (a 512x512 search pushes
  /// several times its open list), and a search grows no memory once its open list stops
  /// growing.
  std::uint32_t newItem(Id id, std::uint32_t next);

  std::vector<Item> items_;   ///< the entries' slots, in use or in the free list
  std::uint32_t free_ = kNone;  ///< the free slots, linked through Item::next
  std::size_t size_ = 0;
};

// Inline: these run once or more per expansion.

inline std::uint32_t BucketQueue::newItem(Id id, std::uint32_t next) {
  if (free_ != kNone) {  // the slot of the last entry popped: still in cache
    const std::uint32_t item = free_;
    free_ = items_[item].next;
    items_[item] = {id, next};
    return item;
  }
  items_.push_back({id, next});
  return static_cast<std::uint32_t>(items_.size() - 1);
}

inline void BucketQueue::push(Id id, Cost f) {
  const std::uint64_t bucket = f >> kBucketShift;
  if (bucket < cursor_) cursor_ = bucket;  // only before the first pop: f never falls below it
  std::vector<Run>& runs = buckets_[bucket & mask_];
  ++size_;
  // Runs are in decreasing f, the smallest at the back; a bucket rarely holds more than two.
  std::size_t i = runs.size();
  while (i > 0 && runs[i - 1].f < f) --i;
  if (i > 0 && runs[i - 1].f == f) {
    runs[i - 1].head = newItem(id, runs[i - 1].head);
    return;
  }
  const std::uint32_t item = newItem(id, kNone);
  runs.insert(runs.begin() + static_cast<std::ptrdiff_t>(i), Run{f, item});
}

inline Cost BucketQueue::minF() {
  while (buckets_[cursor_ & mask_].empty()) ++cursor_;
  return buckets_[cursor_ & mask_].back().f;
}

inline BucketQueue::Id BucketQueue::pop() {
  minF();
  std::vector<Run>& runs = buckets_[cursor_ & mask_];
  Run& run = runs.back();
  const std::uint32_t at = run.head;
  const Item item = items_[at];
  items_[at].next = free_;
  free_ = at;
  run.head = item.next;
  if (run.head == kNone) runs.pop_back();
  --size_;
  return item.id;
}

}  // namespace agv::planner
