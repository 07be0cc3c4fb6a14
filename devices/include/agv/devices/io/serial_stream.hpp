#pragma once

#include <atomic>
#include <memory>
#include <string>

#include "agv/devices/io/byte_stream.hpp"
#include "agv/devices/io/endpoint.hpp"

namespace agv::devices::io {

/// A serial port (termios): baud rate, parity, data and stop bits, raw mode. Works on a pty too.
class SerialStream final : public ByteStream {
 public:
  /// Opens and configures `path`; throws DeviceError naming the port and the reason.
  SerialStream(const std::string& path, const SerialOptions& options);
  ~SerialStream() override;
  SerialStream(const SerialStream&) = delete;
  SerialStream& operator=(const SerialStream&) = delete;

  ReadResult readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) override;
  void writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout) override;
  void close() override;
  std::string describe() const override { return "serial://" + path_; }

 private:
  std::atomic<int> fd_;
  std::string path_;
};

/// A pseudo-terminal pair for tests and emulators: the master end as a stream, and the slave's
/// path that a SerialStream (the driver) opens.
struct PtyPair {
  std::unique_ptr<ByteStream> master;
  std::string slave_path;
};
PtyPair openPty();
/// The same as a raw master file descriptor (the caller closes it), for code that drives the
/// line itself (the libmodbus RTU emulator).
int openPtyMaster(std::string& slave_path);

}  // namespace agv::devices::io
