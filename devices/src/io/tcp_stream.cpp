#include "agv/devices/io/tcp_stream.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "fd_util.hpp"

namespace agv::devices::io {

bool isConnectedToItself(int fd) {
  sockaddr_storage local{};
  sockaddr_storage peer{};
  socklen_t local_len = sizeof local;
  socklen_t peer_len = sizeof peer;
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &local_len) != 0 ||
      ::getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &peer_len) != 0) {
    return false;
  }
  return local_len == peer_len && std::memcmp(&local, &peer, local_len) == 0;
}

std::unique_ptr<TcpStream> TcpStream::connect(const std::string& host, int port,
                                              std::chrono::milliseconds timeout) {
  const std::string where = host + ":" + std::to_string(port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const int rc = ::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &found);
  if (rc != 0) throw DeviceError("tcp://" + where + ": cannot resolve host: " + ::gai_strerror(rc));
  std::string last_error = "no address";
  for (addrinfo* a = found; a != nullptr; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) {
      last_error = std::strerror(errno);
      continue;
    }
    int r = ::connect(fd, a->ai_addr, a->ai_addrlen);
    if (r != 0 && errno == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      const int ready = ::poll(&p, 1, static_cast<int>(timeout.count()));
      if (ready == 1) {
        int err = 0;
        socklen_t len = sizeof err;
        ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
        r = err == 0 ? 0 : -1;
        errno = err;
      } else {
        r = -1;
        if (ready == 0) errno = ETIMEDOUT;
      }
    }
    if (r == 0 && isConnectedToItself(fd)) {
      r = -1;
      errno = ECONNREFUSED;
    }
    if (r == 0) {
      const int one = 1;
      ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      ::freeaddrinfo(found);
      return std::make_unique<TcpStream>(fd, where);
    }
    last_error = std::strerror(errno);
    ::close(fd);
  }
  ::freeaddrinfo(found);
  throw DeviceError("tcp://" + where + ": cannot connect: " + last_error);
}

TcpStream::TcpStream(int fd, std::string peer) : fd_(fd), peer_(std::move(peer)) { setNonBlocking(fd); }

TcpStream::~TcpStream() { close(); }

void TcpStream::close() {
  const int fd = fd_.exchange(-1);
  if (fd >= 0) {
    ::shutdown(fd, SHUT_RDWR);
    ::close(fd);
  }
}

ReadResult TcpStream::readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) {
  return readFd(fd_.load(), out, timeout, describe(), [](int fd, std::span<std::uint8_t> buf) {
    return ::recv(fd, buf.data(), buf.size(), 0);
  });
}

void TcpStream::writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout) {
  writeFd(fd_.load(), bytes, timeout, describe(), [](int fd, std::span<const std::uint8_t> buf) {
    return ::send(fd, buf.data(), buf.size(), MSG_NOSIGNAL);
  });
}

int TcpListener::listenOn(const std::string& bind_address, int port, int& bound_port) {
  const std::string where = bind_address + ":" + std::to_string(port);
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) throw DeviceError("tcp://" + where + ": socket: " + std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  const std::string host = bind_address == "localhost" ? "127.0.0.1" : bind_address;
  if (::inet_pton(AF_INET, host.c_str(), &addr.sin_addr) != 1) {
    ::close(fd);
    throw DeviceError("tcp://" + where + ": not an IPv4 address to listen on");
  }
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(fd, 8) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    throw DeviceError("tcp://" + where + ": cannot listen: " + why);
  }
  socklen_t len = sizeof addr;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  bound_port = ntohs(addr.sin_port);
  return fd;
}

TcpListener::TcpListener(const std::string& bind_address, int port) : bind_address_(bind_address), fd_(-1) {
  fd_ = listenOn(bind_address, port, port_);
}

void TcpListener::suspend() { close(); }

void TcpListener::resume() {
  if (fd_ >= 0) return;
  int bound = 0;
  fd_ = listenOn(bind_address_, port_, bound);
}

TcpListener::~TcpListener() { close(); }

void TcpListener::close() {
  const int fd = fd_.exchange(-1);
  if (fd >= 0) ::close(fd);
}

std::unique_ptr<TcpStream> TcpListener::accept(std::chrono::milliseconds timeout) {
  const int fd = fd_.load();
  if (fd < 0) return nullptr;
  pollfd p{fd, POLLIN, 0};
  if (::poll(&p, 1, static_cast<int>(timeout.count())) != 1 || (p.revents & POLLIN) == 0) return nullptr;
  sockaddr_in peer{};
  socklen_t len = sizeof peer;
  const int client = ::accept4(fd, reinterpret_cast<sockaddr*>(&peer), &len, SOCK_CLOEXEC);
  if (client < 0) return nullptr;
  const int one = 1;
  ::setsockopt(client, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  char ip[INET_ADDRSTRLEN] = "?";
  ::inet_ntop(AF_INET, &peer.sin_addr, ip, sizeof ip);
  return std::make_unique<TcpStream>(client, std::string(ip) + ":" + std::to_string(ntohs(peer.sin_port)));
}

}  // namespace agv::devices::io
