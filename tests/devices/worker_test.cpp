#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "agv/devices/io/worker.hpp"

using namespace agv::devices::io;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

/// Captures the worker log for the test's lifetime and restores the default after it.
class LogCapture {
 public:
  LogCapture() {
    setWorkerLog([this](std::string_view worker, std::string_view what) {
      std::lock_guard lock(mutex_);
      lines_.emplace_back(std::string(worker), std::string(what));
    });
  }
  ~LogCapture() { setWorkerLog({}); }
  LogCapture(const LogCapture&) = delete;
  LogCapture& operator=(const LogCapture&) = delete;

  std::vector<std::pair<std::string, std::string>> lines() const {
    std::lock_guard lock(mutex_);
    return lines_;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<std::pair<std::string, std::string>> lines_;
};

template <typename Pred>
bool eventually(Pred pred, Clock::duration within = 5s) {
  const auto deadline = Clock::now() + within;
  while (!pred()) {
    if (Clock::now() > deadline) return false;
    std::this_thread::sleep_for(1ms);
  }
  return true;
}

std::uint64_t exceptionsOf(const std::string& name) {
  const auto counts = workerExceptions();
  const auto it = counts.find(name);
  return it == counts.end() ? 0 : it->second;
}

}  // namespace

TEST_CASE("a periodic worker steps at its rate until stopped", "[devices][worker]") {
  std::atomic<int> steps{0};
  const auto start = Clock::now();
  Worker w = Worker::periodic("test-rate", 10ms, [&] { ++steps; });
  CHECK(w.running());
  CHECK(w.name() == "test-rate");
  std::this_thread::sleep_for(300ms);
  w.stop();
  const double elapsed_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  CHECK_FALSE(w.running());
  const int n = steps;
  // Fixed rate, never a burst: at most one step per period of the run. At least a few even on a
  // slow sanitizer build.
  CHECK(n <= static_cast<int>(elapsed_ms / 10.0) + 1);
  CHECK(n >= 5);
  std::this_thread::sleep_for(30ms);
  CHECK(steps == n);  // none after stop()
}

TEST_CASE("stopping a periodic worker does not wait out its period", "[devices][worker]") {
  std::atomic<int> steps{0};
  Worker w = Worker::periodic("test-slow", 10s, [&] { ++steps; });
  std::this_thread::sleep_for(20ms);
  const auto t0 = Clock::now();
  w.stop();
  CHECK(Clock::now() - t0 < 1s);
  CHECK(steps == 0);
  w.stop();  // idempotent
}

TEST_CASE("an exception in a periodic step is logged with the worker's name, counted, and the worker goes on",
          "[devices][worker]") {
  LogCapture log;
  const std::uint64_t before = exceptionsOf("test-throws");
  std::atomic<int> steps{0};
  Worker w = Worker::periodic("test-throws", 5ms, [&] {
    if (++steps == 1) throw std::runtime_error("first step failed");
  });
  REQUIRE(eventually([&] { return steps >= 4; }));
  w.stop();
  const auto lines = log.lines();
  REQUIRE(lines.size() == 1);
  CHECK(lines[0].first == "test-throws");
  CHECK(lines[0].second == "first step failed");
  CHECK(exceptionsOf("test-throws") == before + 1);
}

TEST_CASE("an exception ends a blocking body and is logged and counted", "[devices][worker]") {
  LogCapture log;
  const std::uint64_t before = exceptionsOf("test-body");
  Worker w("test-body", [](std::stop_token) { throw std::logic_error("lost the device"); });
  REQUIRE(eventually([&] { return exceptionsOf("test-body") == before + 1; }));
  w.stop();
  const auto lines = log.lines();
  REQUIRE(lines.size() == 1);
  CHECK(lines[0].first == "test-body");
  CHECK(lines[0].second == "lost the device");

  Worker odd("test-odd", [](std::stop_token) { throw 42; });
  REQUIRE(eventually([&] { return exceptionsOf("test-odd") >= 1; }));
}

TEST_CASE("the destructor stops and joins a blocking body", "[devices][worker]") {
  std::atomic<bool> started{false}, ended{false};
  const auto t0 = Clock::now();
  {
    Worker w("test-join", [&](std::stop_token token) {
      started = true;
      while (sleepFor(token, 10s)) {
      }
      std::this_thread::sleep_for(20ms);  // the destructor waits for this too
      ended = true;
    });
    REQUIRE(eventually([&] { return started.load(); }));
  }
  CHECK(ended);
  CHECK(Clock::now() - t0 < 1s);
}

TEST_CASE("sleepFor sleeps its time unless stop is requested", "[devices][worker]") {
  std::stop_source source;
  const auto t0 = Clock::now();
  CHECK(sleepFor(source.get_token(), 20ms));
  CHECK(Clock::now() - t0 >= 20ms);
  source.request_stop();
  CHECK_FALSE(sleepFor(source.get_token(), 10s));
}

TEST_CASE("assigning a worker stops the one it replaces", "[devices][worker]") {
  std::atomic<bool> first_ended{false};
  Worker w;
  CHECK_FALSE(w.running());
  w = Worker("test-first", [&](std::stop_token token) {
    while (sleepFor(token, 10s)) {
    }
    first_ended = true;
  });
  REQUIRE(w.running());
  w = Worker::periodic("test-second", 10s, [] {});
  CHECK(first_ended);
  CHECK(w.name() == "test-second");
  CHECK(w.running());
}
