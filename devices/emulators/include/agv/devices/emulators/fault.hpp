#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "agv/devices/io/byte_stream.hpp"
#include "agv/devices/io/worker.hpp"

namespace agv::devices::emulators {

/// Faults an emulator can inject on demand. Each lasts the duration given with it (0: once).
enum class Fault {
  CloseConnection,  ///< drop the client's connection and refuse new ones for the duration
  Stall,            ///< answer nothing for the duration, across reconnects
  Garbage,          ///< write random bytes into the stream (once, or every 20 ms for the duration)
  CorruptChecksum,  ///< corrupt the next telegram, or every one for the duration
};

/// "disconnect", "stall", "garbage", "corrupt": the names the API and the tools use.
std::optional<Fault> parseFault(std::string_view name);
std::string_view toString(Fault f);

/// When an emulated device is unreachable, silent, noisy or corrupting, on the emulator's clock:
/// the wall clock, or the simulated world's time in lockstep, so that "20 s" means 20 s of
/// whatever drives the device. Thread-safe.
class FaultSchedule {
 public:
  using Clock = std::function<double()>;  ///< seconds
  FaultSchedule();
  /// Replaces the clock (the default counts wall seconds since construction).
  void setClock(Clock clock);
  double now() const;
  void start(Fault fault, std::chrono::milliseconds duration);
  bool down() const { return active(down_until_); }
  bool stalled() const { return active(stall_until_); }
  bool garbling() const { return active(garbage_until_); }
  bool corrupting() const { return active(corrupt_until_); }

 private:
  bool active(const std::atomic<double>& until) const { return now() < until.load(); }
  mutable std::mutex mutex_;
  Clock clock_;
  std::atomic<double> down_until_{-1.0}, stall_until_{-1.0}, garbage_until_{-1.0}, corrupt_until_{-1.0};
};

/// The serving thread shared by the stream emulators: accepts a client (TCP) or keeps one stream
/// (a pty master), runs a session on it until the client leaves or a CloseConnection fault, and
/// queues faults for the session to apply. While a CloseConnection fault lasts, the listening
/// socket is closed: connecting is refused, as with a device that is switched off.
class EmulatorHost {
 public:
  using Acceptor = std::function<std::unique_ptr<io::ByteStream>(std::chrono::milliseconds)>;
  /// Runs one client; returns when the client is gone or the host stops.
  using Session = std::function<void(io::ByteStream&)>;
  /// Closes (false) or reopens (true) the listening socket; empty for a serial line.
  using Listening = std::function<void(bool)>;

  /// `name` names the serving worker in logs and metrics.
  explicit EmulatorHost(std::string name = "emulator host") : name_(std::move(name)) {}
  ~EmulatorHost() { stop(); }
  EmulatorHost(const EmulatorHost&) = delete;
  EmulatorHost& operator=(const EmulatorHost&) = delete;

  /// Starts the serving worker. An exception escaping the acceptor or a session, other than the
  /// client's DeviceError, ends it (logged and counted under the host's name).
  void start(Acceptor acceptor, Session session, Listening listening = {});
  void stop();
  /// Stop was requested: the session returns. From the session (the serving thread) only.
  bool stopping() const { return stop_.stop_requested(); }

  void inject(Fault fault, std::chrono::milliseconds duration);
  /// One-shot faults queued since the last call (the session polls this).
  std::vector<std::pair<Fault, std::chrono::milliseconds>> takeFaults();
  std::uint64_t connections() const { return connections_; }
  FaultSchedule& schedule() { return schedule_; }
  const FaultSchedule& schedule() const { return schedule_; }

  /// Random-looking bytes that never contain 0x02, so they never look like a frame start.
  static std::vector<std::uint8_t> garbage(std::size_t n, std::uint64_t& seed);

 private:
  std::string name_;
  std::atomic<std::uint64_t> connections_{0};
  std::mutex mutex_;
  std::vector<std::pair<Fault, std::chrono::milliseconds>> faults_;
  FaultSchedule schedule_;
  std::stop_token stop_;  ///< the serving worker's, set and read on its thread
  io::Worker worker_;  ///< last: it stops before the state it uses goes
};

}  // namespace agv::devices::emulators
