#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <string>

#include "agv/devices/io/byte_stream.hpp"

namespace agv::devices::io {

/// True if a connected TCP socket's two ends are the same address and port: a connect to a port
/// that nobody listens on, in the kernel's ephemeral range, can be given that very port as its
/// own and "succeed" (TCP simultaneous open with itself). Such a socket holds the port against
/// the server that wants to listen there, so connectors treat it as refused.
bool isConnectedToItself(int fd);

/// A TCP connection over POSIX sockets with poll() timeouts (no Asio: 0.2 s per TU).
class TcpStream final : public ByteStream {
 public:
  /// Connects to host:port; throws DeviceError naming the address if that fails in time.
  static std::unique_ptr<TcpStream> connect(const std::string& host, int port,
                                            std::chrono::milliseconds timeout);
  /// Takes ownership of a connected socket.
  TcpStream(int fd, std::string peer);
  ~TcpStream() override;
  TcpStream(const TcpStream&) = delete;
  TcpStream& operator=(const TcpStream&) = delete;

  ReadResult readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) override;
  void writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout) override;
  void close() override;
  std::string describe() const override { return "tcp://" + peer_; }

 private:
  std::atomic<int> fd_;
  std::string peer_;
};

/// A listening TCP socket for emulators. Port 0 picks a free port.
class TcpListener {
 public:
  TcpListener(const std::string& bind_address, int port);
  ~TcpListener();
  TcpListener(const TcpListener&) = delete;
  TcpListener& operator=(const TcpListener&) = delete;

  int port() const { return port_; }
  /// Waits up to `timeout` for a client; nullptr on timeout or after close().
  std::unique_ptr<TcpStream> accept(std::chrono::milliseconds timeout);
  void close();
  /// Closes the listening socket (connecting is refused) and opens it again on the same port.
  void suspend();
  void resume();
  /// The listening socket (-1 while suspended or closed), for a library that accepts itself.
  int fd() const { return fd_; }

 private:
  static int listenOn(const std::string& bind_address, int port, int& bound_port);
  std::string bind_address_;
  std::atomic<int> fd_;
  int port_ = 0;
};

}  // namespace agv::devices::io
