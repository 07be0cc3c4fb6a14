#include "agv/planner/bucket_queue.hpp"

#include <catch2/catch.hpp>

#include <algorithm>
#include <random>
#include <vector>

using namespace agv::planner;

TEST_CASE("bucket queue: a search's pushes and pops come out in order of f",
          "[planner][bucket_queue]") {
  // A search's pattern: pop the smallest, push a few entries at most `window` above it.
  const Cost window = 2 * 1'414'213'562ULL;
  BucketQueue q(window);
  std::mt19937_64 rng(7);
  std::vector<Cost> f_of;  // f of every id pushed
  const auto push = [&](Cost f) {
    q.push(static_cast<BucketQueue::Id>(f_of.size()), f);
    f_of.push_back(f);
  };
  push(5'000'000'000ULL);
  Cost last_f = 0;
  bool first = true;
  std::size_t pops = 0;
  while (!q.empty() && pops < 20000) {
    const Cost min_f = q.minF();
    const BucketQueue::Id id = q.pop();
    ++pops;
    REQUIRE(f_of[id] == min_f);
    if (!first) REQUIRE(f_of[id] >= last_f);
    first = false;
    last_f = f_of[id];
    if (f_of.size() < 15000) {
      const int children = static_cast<int>(rng() % 4);
      for (int c = 0; c < children; ++c) {
        const Cost step = rng() % 3 == 0 ? 0 : rng() % window;  // repeats of f are common
        push(last_f + step);
      }
    }
  }
  CHECK(q.empty());
  CHECK(pops == f_of.size());
}

TEST_CASE("bucket queue: LIFO among equal f", "[planner][bucket_queue]") {
  BucketQueue q(4'000'000'000ULL);
  q.push(1, 10'000'000'000ULL);
  q.push(2, 10'000'000'000ULL);
  q.push(3, 10'000'000'001ULL);  // same bucket, one unit more: after both
  q.push(4, 10'000'000'000ULL);
  CHECK(q.pop() == 4);
  CHECK(q.pop() == 2);
  CHECK(q.pop() == 1);
  CHECK(q.minF() == 10'000'000'001ULL);
  CHECK(q.pop() == 3);
  CHECK(q.empty());
}

TEST_CASE("bucket queue: pushes before the first pop may come in any order, and after the queue "
          "empties no smaller than the last pop", "[planner][bucket_queue]") {
  BucketQueue q(4'000'000'000ULL);
  q.push(1, 3'000'000'000ULL);
  q.push(2, 1'000'000'000ULL);  // smaller than the first push: still first out
  q.push(3, 2'000'000'000ULL);
  CHECK(q.pop() == 2);
  CHECK(q.pop() == 3);
  CHECK(q.pop() == 1);
  REQUIRE(q.empty());
  // Empty now; an expansion of the last pop (f = 3e9) pushes a larger f, then a smaller one
  // that is still no smaller than the pop. The second must come out first.
  q.push(4, 5'500'000'000ULL);
  q.push(5, 3'000'000'000ULL);
  CHECK(q.pop() == 5);
  CHECK(q.pop() == 4);
  // Far along the ring (many windows on), the order holds after wrapping round.
  Cost f = 3'000'000'000ULL;
  for (BucketQueue::Id id = 10; id < 2000; ++id) {
    f += 1'700'000'000ULL;
    q.push(id, f + 900'000'000ULL);
    q.push(id + 10000, f);
    CHECK(q.pop() == id + 10000);
    CHECK(q.pop() == id);
  }
  CHECK(q.empty());
  std::size_t seen = 0;
  q.push(1, f);
  q.push(2, f + 1);
  q.push(3, f);
  q.pop();
  q.forEach([&](BucketQueue::Id) { ++seen; });
  CHECK(seen == 2);
  q.clear();
  CHECK(q.empty());
  q.push(9, 1);  // after clear() any f again
  CHECK(q.pop() == 9);
}

TEST_CASE("bucket queue: a popped entry's slot is used again, so its memory follows the open list",
          "[planner][bucket_queue]") {
  // A long search whose open list stays about 200 entries: 100 000 pushes. Every id comes out
  // once, in order of f, and the memory is what ~200 entries need, not 100 000.
  const Cost window = 2 * 1'414'213'562ULL;
  BucketQueue q(window);
  std::mt19937_64 rng(11);
  std::vector<Cost> f_of;
  std::vector<int> popped;
  const auto push = [&](Cost f) {
    q.push(static_cast<BucketQueue::Id>(f_of.size()), f);
    f_of.push_back(f);
    popped.push_back(0);
  };
  for (int i = 0; i < 200; ++i) push(5'000'000'000ULL + rng() % window);
  const std::size_t empty_bytes = BucketQueue(window).memoryBytes();
  std::size_t most_bytes = 0;
  Cost last_f = 0;
  while (!q.empty()) {
    const Cost min_f = q.minF();
    const BucketQueue::Id id = q.pop();
    REQUIRE(f_of[id] == min_f);
    REQUIRE(min_f >= last_f);
    last_f = min_f;
    ++popped[id];
    if (f_of.size() < 100000) push(last_f + rng() % window);  // one out, one in
    most_bytes = std::max(most_bytes, q.memoryBytes());
  }
  CHECK(f_of.size() == 100000);
  CHECK(std::count(popped.begin(), popped.end(), 1) == 100000);
  // 200 entries of 8 bytes and the runs (16 bytes each, one an f) of the buckets they fill, at
  // the most each bucket ever held: under 64 KiB. A slot a push would take 800 000 bytes.
  CHECK(most_bytes - empty_bytes < 64 * 1024);
}
