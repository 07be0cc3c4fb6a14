#include "agv/planner/indexed_heap.hpp"

#include <catch2/catch.hpp>
#include <map>

#include "agv/planner/map_generator.hpp"

using namespace agv::planner;

TEST_CASE("indexed heap agrees with a reference under random operations", "[planner][heap]") {
  constexpr std::uint32_t kIds = 200;
  IndexedHeap heap(kIds);
  std::map<std::uint32_t, HeapKey> ref;
  SplitMix64 rng(99);
  for (int step = 0; step < 20000; ++step) {
    const auto id = static_cast<std::uint32_t>(rng.below(kIds));
    const HeapKey key{static_cast<std::uint64_t>(rng.below(50)), static_cast<std::uint64_t>(rng.below(50))};
    switch (rng.below(4)) {
      case 0:
      case 1:
        heap.upsert(id, key);
        ref[id] = key;
        break;
      case 2:
        if (ref.count(id) != 0) {
          heap.remove(id);
          ref.erase(id);
        }
        break;
      default:
        if (!ref.empty()) {
          HeapKey best = ref.begin()->second;
          for (const auto& [i, k] : ref) best = k < best ? k : best;
          REQUIRE(heap.topKey() == best);
          const auto top = heap.pop();
          REQUIRE(ref.at(top) == best);
          ref.erase(top);
        }
    }
    REQUIRE(heap.size() == ref.size());
    REQUIRE(heap.contains(id) == (ref.count(id) != 0));
  }
  heap.clear();
  CHECK(heap.empty());
  for (std::uint32_t i = 0; i < kIds; ++i) CHECK_FALSE(heap.contains(i));
}

TEST_CASE("keys compare lexicographically", "[planner][heap]") {
  CHECK(HeapKey{1, 9} < HeapKey{2, 0});
  CHECK(HeapKey{2, 0} < HeapKey{2, 1});
  CHECK_FALSE(HeapKey{2, 1} < HeapKey{2, 1});
}

TEST_CASE("indexed heap: entries appended unordered, then heapified or re-keyed, pop in key order", "[planner][heap]") {
  // Sizes round full levels (1, 3, 7, 15 entries fill them): the last parent with one child or
  // two, a heap of one (no parent at all), none.
  for (const std::uint32_t n : {0U, 1U, 2U, 3U, 4U, 7U, 8U, 15U, 16U, 1000U}) {
    IndexedHeap heap(n);
    SplitMix64 rng(n + 7);
    for (std::uint32_t i = 0; i < n; ++i) heap.appendUnordered(i, {static_cast<std::uint64_t>(rng.below(30)), static_cast<std::uint64_t>(rng.below(30))});
    heap.heapify();
    HeapKey last{0, 0};
    for (std::uint32_t i = 0; i < n; ++i) {
      const HeapKey k = heap.topKey();
      INFO("size " << n << ", pop " << i);
      REQUIRE_FALSE(k < last);
      last = k;
      heap.pop();
    }
    CHECK(heap.empty());
    // Re-keyed: every entry's new key counts down with its id, so they pop highest id first.
    for (std::uint32_t i = 0; i < n; ++i) heap.insert(i, {static_cast<std::uint64_t>(rng.below(30)), 0});
    heap.rekey([n](std::uint32_t id) { return HeapKey{n - id, 0}; });
    for (std::uint32_t i = n; i-- > 0;) REQUIRE(heap.pop() == i);
  }
}
