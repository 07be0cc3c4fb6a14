#include "agv/planner/running_stats.hpp"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "agv/planner/map_generator.hpp"
#include "agv/planner/scenario_runner.hpp"

using namespace agv::planner;

namespace {

std::vector<double> randomSamples(std::size_t n, std::uint64_t seed) {
  SplitMix64 rng(seed);
  std::vector<double> v;
  for (std::size_t i = 0; i < n; ++i) v.push_back(1000.0 * rng.uniform());
  return v;
}

/// The nearest rank on a sorted copy: the ceil(q n)-th smallest.
double rank(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(k, 1, v.size()) - 1];
}

}  // namespace

TEST_CASE("RunningStats: empty", "[running_stats]") {
  const RunningStats s;
  CHECK(s.window() == RunningStats::kDefaultWindow);
  CHECK(s.window() == 4096);
  CHECK(s.empty());
  CHECK(s.count() == 0);
  CHECK(s.total() == 0);
  CHECK(s.back() == 0.0);
  CHECK(s.p50() == 0.0);
  CHECK(s.p99() == 0.0);
  CHECK(s.max() == 0.0);
  CHECK(s.mean() == 0.0);
  CHECK(s.lifetimeMax() == 0.0);
  CHECK(s.lifetimeRms() == 0.0);
  CHECK(s.samples().empty());
  CHECK(s.since(0).empty());
  CHECK(RunningStats(0).window() == 1);
}

TEST_CASE("RunningStats: percentiles against a sorted copy while the window is not full", "[running_stats]") {
  for (std::size_t n : {1u, 2u, 7u, 100u, 101u, 999u}) {
    CAPTURE(n);
    const std::vector<double> v = randomSamples(n, 42 + n);
    RunningStats s(1000);
    for (double x : v) s.add(x);
    const Percentiles ref = percentiles(v);  // the sim's summary figures
    CHECK(s.count() == n);
    CHECK(s.total() == n);
    CHECK(s.p50() == ref.median);
    CHECK(s.p99() == ref.p99);
    CHECK(s.p99() == rank(v, 0.99));
    CHECK(s.percentile(0.9) == rank(v, 0.9));
    CHECK(s.percentile(1.0) == *std::max_element(v.begin(), v.end()));
    CHECK(s.max() == *std::max_element(v.begin(), v.end()));
    CHECK(s.lifetimeMax() == s.max());
    double sum = 0, sum2 = 0;
    for (double x : v) sum += x, sum2 += x * x;
    CHECK(s.mean() == Approx(sum / static_cast<double>(n)));
    CHECK(s.lifetimeMean() == Approx(sum / static_cast<double>(n)));
    CHECK(s.lifetimeRms() == Approx(std::sqrt(sum2 / static_cast<double>(n))));
    CHECK(s.samples() == v);
    CHECK(s.back() == v.back());
  }
  RunningStats even(10);
  for (double x : {4.0, 1.0, 3.0, 2.0}) even.add(x);
  CHECK(even.p50() == 2.5);
  CHECK(even.p99() == 4.0);
}

TEST_CASE("RunningStats: wrap-around after N + k samples keeps the last N", "[running_stats]") {
  const std::size_t N = 100, k = 57;
  std::vector<double> v = randomSamples(N + k, 7);
  v[3] = 5000.0;  // an early spike that leaves the window
  RunningStats s(N);
  for (double x : v) s.add(x);
  const std::vector<double> last(v.end() - static_cast<std::ptrdiff_t>(N), v.end());
  CHECK(s.count() == N);
  CHECK(s.total() == N + k);
  CHECK(s.samples() == last);
  CHECK(s.back() == v.back());
  const Percentiles ref = percentiles(last);
  CHECK(s.p50() == ref.median);
  CHECK(s.p99() == ref.p99);
  CHECK(s.max() == *std::max_element(last.begin(), last.end()));
  CHECK(s.max() < 5000.0);
  CHECK(s.lifetimeMax() == 5000.0);  // the lifetime keeps it
  double sum = 0, sum2 = 0;
  for (double x : last) sum += x;
  for (double x : v) sum2 += x * x;
  CHECK(s.mean() == Approx(sum / static_cast<double>(N)));
  CHECK(s.lifetimeRms() == Approx(std::sqrt(sum2 / static_cast<double>(N + k))));

  SECTION("since: what a reader has not seen yet, as far as the window holds it") {
    CHECK(s.since(N + k).empty());
    CHECK(s.since(N + k - 1) == std::vector<double>{v.back()});
    const auto tail = s.since(N + k - 10);
    CHECK(tail == std::vector<double>(v.end() - 10, v.end()));
    CHECK(s.since(0) == last);  // older samples are gone
    CHECK(s.since(k) == last);
  }
  SECTION("many times round the ring") {
    for (int i = 0; i < 1000; ++i) s.add(static_cast<double>(i));
    CHECK(s.count() == N);
    CHECK(s.back() == 999.0);
    CHECK(s.max() == 999.0);
    CHECK(s.p50() == 949.5);  // 900..999
    CHECK(s.p99() == 998.0);  // the 99th of 100
  }
  SECTION("clear forgets everything") {
    s.clear();
    CHECK(s.empty());
    CHECK(s.count() == 0);
    CHECK(s.lifetimeMax() == 0.0);
    s.add(-2.0);
    CHECK(s.lifetimeMax() == -2.0);
    CHECK(s.back() == -2.0);
    CHECK(s.since(0) == std::vector<double>{-2.0});
  }
}
