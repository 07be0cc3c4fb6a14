#include "agv/devices/io/worker.hpp"

#include <pthread.h>

#include <condition_variable>
#include <cstdio>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <utility>

namespace agv::devices::io {

namespace {

void logToStderr(std::string_view worker, std::string_view what) {
  std::fprintf(stderr, "worker %.*s: uncaught exception: %.*s\n", static_cast<int>(worker.size()), worker.data(),
               static_cast<int>(what.size()), what.data());
}

/// The process-wide log hook and counts. Never destroyed: a worker of a static object may still
/// report while the process exits.
struct Registry {
  std::mutex mutex;
  WorkerLog log = logToStderr;
  std::map<std::string, std::uint64_t> exceptions;
};

Registry& registry() {
  static Registry* r = new Registry;
  return *r;
}

void report(const std::string& worker, std::string_view what) {
  Registry& r = registry();
  WorkerLog log;
  {
    std::lock_guard lock(r.mutex);
    ++r.exceptions[worker];
    log = r.log;
  }
  log(worker, what);  // outside the lock: the hook may take locks of its own
}

/// Runs f; an exception escaping it is reported under `worker`. Returns false after one.
template <typename F>
bool guarded(const std::string& worker, F&& f) {
  try {
    f();
    return true;
  } catch (const std::exception& e) {
    report(worker, e.what());
  } catch (...) {
    report(worker, "an exception not derived from std::exception");
  }
  return false;
}

bool sleepUntil(const std::stop_token& token, std::chrono::steady_clock::time_point until) {
  std::mutex m;
  std::condition_variable_any cv;
  std::unique_lock lock(m);
  cv.wait_until(lock, token, until, [] { return false; });  // ends on the deadline or on stop
  return !token.stop_requested();
}

}  // namespace

Worker::Worker(std::string name, Body body) : name_(std::move(name)) {
  if (!body) throw std::invalid_argument("worker " + name_ + ": no body");
  thread_ = std::jthread([name = name_, body = std::move(body)](std::stop_token token) {
    // The kernel's thread name (top, gdb) is at most 15 characters.
    pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());
    guarded(name, [&] { body(std::move(token)); });
  });
}

Worker Worker::periodic(std::string name, std::chrono::steady_clock::duration period, Step step) {
  if (period <= std::chrono::steady_clock::duration::zero()) {
    throw std::invalid_argument("worker " + name + ": the period must be positive");
  }
  if (!step) throw std::invalid_argument("worker " + name + ": no step");
  std::string label = name;
  return Worker(std::move(name), [name = std::move(label), period, step = std::move(step)](std::stop_token token) {
    using Clock = std::chrono::steady_clock;
    auto next = Clock::now() + period;
    while (sleepUntil(token, next)) {
      guarded(name, step);  // logged and counted; the next step comes all the same
      next += period;
      const auto now = Clock::now();
      if (next < now) next = now;  // overran: the next step at once, no burst to catch up
    }
  });
}

Worker& Worker::operator=(Worker&& other) noexcept {
  if (this != &other) {
    stop();
    name_ = std::move(other.name_);
    thread_ = std::move(other.thread_);
  }
  return *this;
}

void Worker::stop() {
  thread_.request_stop();
  if (thread_.joinable()) thread_.join();
}

bool sleepFor(const std::stop_token& token, std::chrono::steady_clock::duration duration) {
  return sleepUntil(token, std::chrono::steady_clock::now() + duration);
}

void setWorkerLog(WorkerLog log) {
  Registry& r = registry();
  std::lock_guard lock(r.mutex);
  r.log = log ? std::move(log) : WorkerLog(logToStderr);
}

std::map<std::string, std::uint64_t> workerExceptions() {
  Registry& r = registry();
  std::lock_guard lock(r.mutex);
  return r.exceptions;
}

}  // namespace agv::devices::io
