#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <stop_token>
#include <string>
#include <string_view>
#include <thread>

namespace agv::devices::io {

/// A named thread: the one way agvd runs a loop (issue 15). A std::jthread whose stop_token the
/// body watches; stop() requests stop and joins, and so does the destructor.
///
/// Exceptions never vanish: one escaping a body or a step is caught, reported to the worker log
/// (setWorkerLog) with the worker's name and counted under that name (workerExceptions()).
///  - A body (the constructor) runs a loop that blocks on its own I/O; after an exception it ends,
///    since its state (a connection, a half-read frame) is unknown.
///  - A periodic worker (periodic()) calls step() every period and continues after an exception:
///    one bad step must not end a server's periodic duty. Its sleep ends at once on stop.
class Worker {
 public:
  using Body = std::function<void(std::stop_token)>;
  using Step = std::function<void()>;

  /// Not running (running() is false); assign a started one to it.
  Worker() = default;
  /// Starts `body` in a new thread named `name`; the body returns when its token asks it to.
  Worker(std::string name, Body body);
  /// Starts a thread that calls `step` every `period`, the first call one period after the start,
  /// at a fixed rate: a step that overruns its period is followed at once by the next, and a
  /// longer delay is not made up with a burst. A step in progress finishes before stop() returns.
  static Worker periodic(std::string name, std::chrono::steady_clock::duration period, Step step);

  ~Worker() { stop(); }
  Worker(Worker&&) noexcept = default;
  /// Stops and joins the thread this worker had, then takes the other's.
  Worker& operator=(Worker&& other) noexcept;
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  /// Asks the body to return (its token's stop_requested(), waits on the token end) without waiting.
  void requestStop() { thread_.request_stop(); }
  /// Requests stop and joins. Idempotent; never call it from the worker's own thread.
  void stop();
  /// Started and not yet joined (also while a body that has returned waits to be joined).
  bool running() const { return thread_.joinable(); }
  /// The token the body gets, for waits outside the worker that must end when it stops.
  std::stop_token stopToken() const { return thread_.get_stop_token(); }
  const std::string& name() const { return name_; }

 private:
  std::string name_;
  std::jthread thread_;
};

/// Sleeps for `duration` or until stop is requested on `token`, whichever comes first. Returns
/// true if it slept the whole time (false: stop requested).
bool sleepFor(const std::stop_token& token, std::chrono::steady_clock::duration duration);

/// Where worker exceptions are reported: (worker name, exception's what()). Process-wide; called
/// from the failing worker's thread, so it must be thread-safe. The default writes a line to stderr.
using WorkerLog = std::function<void(std::string_view worker, std::string_view what)>;
/// Replaces the worker log; an empty function restores the default.
void setWorkerLog(WorkerLog log);

/// Exceptions that escaped a worker since the process started, per worker name (only names that
/// had one). Thread-safe; for /metrics.
std::map<std::string, std::uint64_t> workerExceptions();

}  // namespace agv::devices::io
