#pragma once

#include <cassert>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace agv::planner {

/// Two-part priority compared lexicographically (D* Lite's [k1; k2]).
struct HeapKey {
  std::uint64_t k1 = 0;
  std::uint64_t k2 = 0;
  friend bool operator<(const HeapKey& a, const HeapKey& b) {
    // One 128-bit comparison (cmp + sbb) instead of two branches: a heap's sift compares keys
    // whose order is unpredictable, and a mispredicted branch costs more than the compare.
    __extension__ using Wide = unsigned __int128;
    return ((static_cast<Wide>(a.k1) << 64) | a.k2) < ((static_cast<Wide>(b.k1) << 64) | b.k2);
  }
  friend bool operator==(const HeapKey&, const HeapKey&) = default;
};

/// Binary min-heap over dense integer ids 0..capacity-1 with O(log n) insert, update (decrease or
/// increase key) and remove, and O(1) membership: a position array indexed by id, 4 bytes per id.
class IndexedHeap {
 public:
  static constexpr std::uint32_t kAbsent = std::numeric_limits<std::uint32_t>::max();

  explicit IndexedHeap(std::size_t capacity = 0) : position_(capacity, kAbsent) {}
  void resize(std::size_t capacity) { position_.assign(capacity, kAbsent); heap_.clear(); }
  void clear() {
    for (const Entry& e : heap_) position_[e.id] = kAbsent;
    heap_.clear();
  }

  bool empty() const { return heap_.empty(); }
  std::size_t size() const { return heap_.size(); }
  bool contains(std::uint32_t id) const { return position_[id] != kAbsent; }
  /// Ids it can hold (0 until resized, for a heap built only when needed).
  std::size_t capacity() const { return position_.size(); }
  std::uint32_t top() const { return heap_.front().id; }
  HeapKey topKey() const { return heap_.front().key; }
  HeapKey keyOf(std::uint32_t id) const { return heap_[position_[id]].key; }
  std::size_t memoryBytes() const {
    return position_.capacity() * sizeof(std::uint32_t) + heap_.capacity() * sizeof(Entry);
  }

  void insert(std::uint32_t id, HeapKey key) {
    assert(!contains(id) && "id already in heap");
    heap_.push_back({key, id});
    position_[id] = static_cast<std::uint32_t>(heap_.size() - 1);
    siftUp(heap_.size() - 1);
  }
  /// Inserts `id` or changes its key.
  void upsert(std::uint32_t id, HeapKey key) {
    if (!contains(id)) {
      insert(id, key);
      return;
    }
    const std::size_t i = position_[id];
    const HeapKey old = heap_[i].key;
    heap_[i].key = key;
    if (key < old) {
      siftUp(i);
    } else {
      siftDown(i);
    }
  }
  void remove(std::uint32_t id) {
    const std::size_t i = position_[id];
    assert(i != kAbsent && "id not in heap");
    position_[id] = kAbsent;
    const std::size_t last = heap_.size() - 1;
    if (i != last) {
      heap_[i] = heap_[last];
      position_[heap_[i].id] = static_cast<std::uint32_t>(i);
      heap_.pop_back();
      if (i > 0 && heap_[i].key < heap_[(i - 1) / 2].key) {
        siftUp(i);
      } else {
        siftDown(i);
      }
    } else {
      heap_.pop_back();
    }
  }
  /// Adds `id` without restoring the heap order; call heapify() before any other operation.
  void appendUnordered(std::uint32_t id, HeapKey key) {
    assert(!contains(id) && "id already in heap");
    heap_.push_back({key, id});
    position_[id] = static_cast<std::uint32_t>(heap_.size() - 1);
  }
  /// Restores the heap order after appendUnordered, in O(n).
  void heapify() {
    for (std::size_t i = heap_.size() / 2; i-- > 0;) siftDown(i);
  }
  /// Gives every entry the key `key_of(id)` and restores the heap order, in O(n).
  template <typename KeyOf>
  void rekey(KeyOf key_of) {
    for (Entry& e : heap_) e.key = key_of(e.id);
    for (std::size_t i = heap_.size() / 2; i-- > 0;) siftDown(i);
  }
  std::uint32_t pop() {
    const std::uint32_t id = top();
    remove(id);
    return id;
  }

 private:
  struct Entry {
    HeapKey key;
    std::uint32_t id;
  };

  void siftUp(std::size_t i) {
    const Entry moving = heap_[i];
    while (i > 0) {
      const std::size_t parent = (i - 1) / 2;
      if (!(moving.key < heap_[parent].key)) break;
      heap_[i] = heap_[parent];
      position_[heap_[i].id] = static_cast<std::uint32_t>(i);
      i = parent;
    }
    heap_[i] = moving;
    position_[moving.id] = static_cast<std::uint32_t>(i);
  }
  void siftDown(std::size_t i) {
    const Entry moving = heap_[i];
    const std::size_t n = heap_.size();
    while (true) {
      std::size_t child = 2 * i + 1;
      if (child >= n) break;
      if (child + 1 < n && heap_[child + 1].key < heap_[child].key) ++child;
      if (!(heap_[child].key < moving.key)) break;
      heap_[i] = heap_[child];
      position_[heap_[i].id] = static_cast<std::uint32_t>(i);
      i = child;
    }
    heap_[i] = moving;
    position_[moving.id] = static_cast<std::uint32_t>(i);
  }

  std::vector<Entry> heap_;
  std::vector<std::uint32_t> position_;
};

}  // namespace agv::planner
