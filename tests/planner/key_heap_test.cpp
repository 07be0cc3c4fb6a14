#include "agv/planner/key_heap.hpp"

#include <catch2/catch.hpp>
#include <set>
#include <utility>

#include "agv/planner/map_generator.hpp"

using namespace agv::planner;

namespace {

// The heap's order is the key's alone; the reference keeps (key, id) pairs, and any entry of the
// smallest key is a right top.
using Ref = std::multiset<std::pair<std::pair<std::uint64_t, std::uint64_t>, std::uint32_t>>;

std::pair<std::uint64_t, std::uint64_t> parts(const HeapKey& k) { return {k.k1, k.k2}; }

void requireTop(const KeyHeap& heap, const Ref& ref) {
  REQUIRE(heap.size() == ref.size());
  if (ref.empty()) {
    REQUIRE(heap.empty());
    return;
  }
  REQUIRE(parts(heap.top().key) == ref.begin()->first);
  // The top's (key, id) is in the reference: the heap gives back what it was given.
  REQUIRE(ref.count({parts(heap.top().key), heap.top().id}) == 1);
}

}  // namespace

TEST_CASE("key heap agrees with a reference under random pushes, pops, replacements and rebuilds",
          "[planner][heap]") {
  KeyHeap heap;
  Ref ref;
  SplitMix64 rng(7);
  std::uint32_t next_id = 0;
  for (int step = 0; step < 40000; ++step) {
    // Few distinct keys: ties in k1, and in both parts, are common, as in D* Lite.
    const HeapKey key{static_cast<std::uint64_t>(rng.below(40)), static_cast<std::uint64_t>(rng.below(8))};
    const auto op = rng.below(10);
    if (op < 5 || ref.empty()) {
      heap.push(next_id, key);
      ref.insert({parts(key), next_id++});
    } else if (op < 8) {
      const KeyHeap::Entry top = heap.top();
      ref.erase(ref.find({parts(top.key), top.id}));
      heap.pop();
    } else if (op < 9) {
      const KeyHeap::Entry top = heap.top();
      ref.erase(ref.find({parts(top.key), top.id}));
      heap.replaceTop(next_id, key);
      ref.insert({parts(key), next_id++});
    } else if (step % 2 == 0) {
      // Drop the odd ids and turn the order of k2 round for the rest, as D* Lite's switch of
      // tie order does.
      heap.rebuild([](KeyHeap::Entry& e) {
        if (e.id % 2 == 1) return false;
        e.key.k2 = 100 - e.key.k2;
        return true;
      });
      Ref kept;
      for (const auto& [k, id] : ref) {
        if (id % 2 == 0) kept.insert({{k.first, 100 - k.second}, id});
      }
      ref = std::move(kept);
    } else {
      // A batch appended out of order, then the order restored at once.
      for (int j = 0; j < 20; ++j) {
        const HeapKey k{static_cast<std::uint64_t>(rng.below(40)), static_cast<std::uint64_t>(rng.below(8))};
        heap.appendUnordered(next_id, k);
        ref.insert({parts(k), next_id++});
      }
      heap.heapify();
    }
    requireTop(heap, ref);
  }
  // Drained, in order.
  std::pair<std::uint64_t, std::uint64_t> last{0, 0};
  while (!heap.empty()) {
    const auto k = parts(heap.top().key);
    REQUIRE(last <= k);
    last = k;
    ref.erase(ref.find({k, heap.top().id}));
    heap.pop();
  }
  REQUIRE(ref.empty());
}
