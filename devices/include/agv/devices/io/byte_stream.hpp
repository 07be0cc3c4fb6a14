#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>

namespace agv::devices::io {

/// The environment failed: a socket or port could not be opened, a connection broke. Thrown by
/// transports; drivers turn it into a link state and reconnect.
class DeviceError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class ReadStatus {
  Ok,       ///< bytes were read
  Timeout,  ///< nothing arrived in time
  Closed,   ///< the peer closed the stream
};

struct ReadResult {
  ReadStatus status = ReadStatus::Timeout;
  std::size_t bytes = 0;
};

/// A byte stream to a device: TCP, a serial port or an in-memory pipe for tests (MRPT's bindIO
/// idea). Blocking with timeouts; one reader and one writer thread at a time.
class ByteStream {
 public:
  virtual ~ByteStream() = default;
  /// Reads what is available (at most out.size() bytes), waiting up to `timeout` for the first.
  /// Throws DeviceError on an I/O error.
  virtual ReadResult readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) = 0;
  /// Writes all bytes, waiting up to `timeout`; throws DeviceError if that fails.
  virtual void writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout) = 0;
  /// Closes the stream; later reads return Closed. Safe to call from another thread.
  virtual void close() = 0;
  /// "tcp://127.0.0.1:2111", "serial:///dev/ttyS0", ...
  virtual std::string describe() const = 0;
};

}  // namespace agv::devices::io
