#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "agv/devices/io/byte_stream.hpp"

namespace agv::devices::emulators {

/// Faults an emulator can inject on demand.
enum class Fault {
  CloseConnection,  ///< drop the client's connection now
  Stall,            ///< answer nothing for the given duration
  Garbage,          ///< write random bytes into the stream once
  CorruptChecksum,  ///< corrupt the next telegram (a bad checksum where the protocol has one)
};

/// The serving thread shared by the stream emulators: accepts a client (TCP) or keeps one stream
/// (a pty master), runs a session on it until the client leaves or a CloseConnection fault, and
/// queues faults for the session to apply.
class EmulatorHost {
 public:
  using Acceptor = std::function<std::unique_ptr<io::ByteStream>(std::chrono::milliseconds)>;
  /// Runs one client; returns when the client is gone or the host stops.
  using Session = std::function<void(io::ByteStream&)>;

  EmulatorHost() = default;
  ~EmulatorHost() { stop(); }
  EmulatorHost(const EmulatorHost&) = delete;
  EmulatorHost& operator=(const EmulatorHost&) = delete;

  void start(Acceptor acceptor, Session session);
  void stop();
  bool stopping() const { return stopping_; }

  void inject(Fault fault, std::chrono::milliseconds duration);
  /// Faults queued since the last call (the session polls this).
  std::vector<std::pair<Fault, std::chrono::milliseconds>> takeFaults();
  std::uint64_t connections() const { return connections_; }

  /// Random-looking bytes that never contain 0x02, so they never look like a frame start.
  static std::vector<std::uint8_t> garbage(std::size_t n, std::uint64_t& seed);

 private:
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  std::atomic<std::uint64_t> connections_{0};
  std::mutex mutex_;
  std::vector<std::pair<Fault, std::chrono::milliseconds>> faults_;
};

}  // namespace agv::devices::emulators
