#pragma once

// Shared poll()-based read and write loops of the file-descriptor transports (private header).

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <span>
#include <string>

#include "agv/devices/io/byte_stream.hpp"

namespace agv::devices::io {

inline void setNonBlocking(int fd) {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags >= 0) ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
}

template <typename ReadFn>
ReadResult readFd(int fd, std::span<std::uint8_t> out, std::chrono::milliseconds timeout,
                  const std::string& what, ReadFn read) {
  if (fd < 0) return {ReadStatus::Closed, 0};
  pollfd p{fd, POLLIN, 0};
  const int r = ::poll(&p, 1, static_cast<int>(timeout.count()));
  if (r == 0) return {ReadStatus::Timeout, 0};
  if (r < 0) {
    if (errno == EINTR) return {ReadStatus::Timeout, 0};
    throw DeviceError(what + ": poll: " + std::strerror(errno));
  }
  if ((p.revents & POLLNVAL) != 0) return {ReadStatus::Closed, 0};
  const auto n = read(fd, out);
  if (n > 0) return {ReadStatus::Ok, static_cast<std::size_t>(n)};
  if (n == 0) return {ReadStatus::Closed, 0};
  if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return {ReadStatus::Timeout, 0};
  if (errno == ECONNRESET || errno == EIO || errno == EBADF) return {ReadStatus::Closed, 0};
  throw DeviceError(what + ": read: " + std::strerror(errno));
}

template <typename WriteFn>
void writeFd(int fd, std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout,
             const std::string& what, WriteFn write) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!bytes.empty()) {
    if (fd < 0) throw DeviceError(what + ": write on a closed stream");
    const auto n = write(fd, bytes);
    if (n > 0) {
      bytes = bytes.subspan(static_cast<std::size_t>(n));
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
      throw DeviceError(what + ": write: " + std::strerror(errno));
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) throw DeviceError(what + ": write timed out");
    pollfd p{fd, POLLOUT, 0};
    ::poll(&p, 1, static_cast<int>(left.count()));
  }
}

}  // namespace agv::devices::io
