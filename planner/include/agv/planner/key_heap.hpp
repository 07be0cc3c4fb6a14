#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "agv/planner/indexed_heap.hpp"

namespace agv::planner {

/// A 4-ary min-heap of (HeapKey, id) entries with no index by id: no decrease-key and no removal
/// but at the top. A caller whose entry goes stale pushes a new one and skips the old one when
/// it comes up (lazy deletion), as D* Lite's loop does. Without the index, a sift moves entries
/// of the heap's own array only: no write into a per-id array at each level, and no 4 bytes a
/// cell. Not thread-safe.
class KeyHeap {
 public:
  struct Entry {
    HeapKey key;
    std::uint32_t id;
    std::uint32_t tag;  ///< the caller's (in what would be padding): D* Lite's start-move epoch
  };

  bool empty() const { return heap_.empty(); }
  /// Entries, stale ones included.
  std::size_t size() const { return heap_.size(); }
  void clear() { heap_.clear(); }
  void reserve(std::size_t entries) { heap_.reserve(entries); }
  const Entry& top() const { return heap_.front(); }
  std::size_t memoryBytes() const { return heap_.capacity() * sizeof(Entry); }

  void push(std::uint32_t id, HeapKey key, std::uint32_t tag = 0) {
    heap_.push_back({key, id, tag});
    siftUp(heap_.size() - 1, {key, id, tag});
  }
  /// Removes the top entry; the heap must not be empty.
  void pop() {
    const Entry last = heap_.back();
    heap_.pop_back();
    if (heap_.empty()) return;
    // The hole goes down to a leaf along the smallest children, and the last entry, which
    // belongs near the bottom, climbs back from there.
    const std::size_t n = heap_.size();
    std::size_t i = 0;
    while (true) {
      const std::size_t child = smallestChild(i, n);
      if (child >= n) break;
      heap_[i] = heap_[child];
      i = child;
    }
    siftUp(i, last);
  }
  /// pop() then push(id, key) in one sift.
  void replaceTop(std::uint32_t id, HeapKey key, std::uint32_t tag = 0) { siftDown(0, {key, id, tag}); }
  /// Adds an entry without restoring the heap order; call heapify() before any other operation.
  void appendUnordered(std::uint32_t id, HeapKey key, std::uint32_t tag = 0) { heap_.push_back({key, id, tag}); }
  /// Restores the heap order after appendUnordered or rebuild, in O(n).
  void heapify() {
    for (std::size_t i = heap_.size() / kArity + 1; i-- > 0;) {
      if (i < heap_.size()) siftDown(i, heap_[i]);
    }
  }
  /// Calls `f(entry)` for every entry, in no particular order.
  template <typename F>
  void forEach(F f) const {
    for (const Entry& e : heap_) f(e);
  }
  /// Keeps the entries for which `keep(entry)` is true, with the key it leaves in them, and
  /// restores the heap order, in O(n).
  template <typename Keep>
  void rebuild(Keep keep) {
    std::size_t kept = 0;
    for (Entry& e : heap_) {
      if (keep(e)) heap_[kept++] = e;
    }
    heap_.resize(kept);
    heapify();
  }

 private:
  /// Four children a node: half the levels of a binary heap, and a node's children side by side
  /// (96 bytes), so a sift waits on half as many loads one after the other.
  static constexpr std::size_t kArity = 4;
  /// The smallest of i's children, or n if it has none.
  std::size_t smallestChild(std::size_t i, std::size_t n) const {
    const std::size_t first = kArity * i + 1;
    if (first >= n) return n;
    std::size_t best = first;
    const std::size_t end = first + kArity < n ? first + kArity : n;
    for (std::size_t c = first + 1; c < end; ++c) {
      if (heap_[c].key < heap_[best].key) best = c;
    }
    return best;
  }
  /// Puts `moving` at position i (whose entry is given up) and lets it climb to its place.
  void siftUp(std::size_t i, const Entry moving) {
    while (i > 0) {
      const std::size_t parent = (i - 1) / kArity;
      if (!(moving.key < heap_[parent].key)) break;
      heap_[i] = heap_[parent];
      i = parent;
    }
    heap_[i] = moving;
  }
  /// Puts `moving` at position i (whose entry is given up) and sifts it down to its place.
  void siftDown(std::size_t i, const Entry moving) {
    const std::size_t n = heap_.size();
    while (true) {
      const std::size_t child = smallestChild(i, n);
      if (child >= n || !(heap_[child].key < moving.key)) break;
      heap_[i] = heap_[child];
      i = child;
    }
    heap_[i] = moving;
  }

  std::vector<Entry> heap_;
};

}  // namespace agv::planner
