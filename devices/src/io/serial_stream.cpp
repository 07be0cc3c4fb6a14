#include "agv/devices/io/serial_stream.hpp"

#include <fcntl.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "fd_util.hpp"

namespace agv::devices::io {

namespace {

speed_t baudConstant(int baud, const std::string& path) {
  switch (baud) {
    case 1200: return B1200;
    case 2400: return B2400;
    case 4800: return B4800;
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 921600: return B921600;
    default:
      throw DeviceError("serial://" + path + ": unsupported baud rate " + std::to_string(baud) +
                        " (1200..921600, standard rates)");
  }
}

void makeRaw(int fd, const SerialOptions& o, const std::string& path) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) throw DeviceError("serial://" + path + ": tcgetattr: " + std::strerror(errno));
  ::cfmakeraw(&tio);
  tio.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | PARODD | CSTOPB | CRTSCTS);
  tio.c_cflag |= CREAD | CLOCAL;
  switch (o.data_bits) {
    case 5: tio.c_cflag |= CS5; break;
    case 6: tio.c_cflag |= CS6; break;
    case 7: tio.c_cflag |= CS7; break;
    case 8: tio.c_cflag |= CS8; break;
    default: throw DeviceError("serial://" + path + ": data bits must be 5..8, got " + std::to_string(o.data_bits));
  }
  if (o.parity != Parity::None) {
    tio.c_cflag |= PARENB;
    tio.c_iflag |= INPCK;
    if (o.parity == Parity::Odd) tio.c_cflag |= PARODD;
  }
  if (o.stop_bits == 2) {
    tio.c_cflag |= CSTOPB;
  } else if (o.stop_bits != 1) {
    throw DeviceError("serial://" + path + ": stop bits must be 1 or 2, got " + std::to_string(o.stop_bits));
  }
  const speed_t speed = baudConstant(o.baud, path);
  ::cfsetispeed(&tio, speed);
  ::cfsetospeed(&tio, speed);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) throw DeviceError("serial://" + path + ": tcsetattr: " + std::strerror(errno));
}

/// The master end of a pty as a stream.
class PtyMaster final : public ByteStream {
 public:
  PtyMaster(int fd, std::string name) : fd_(fd), name_(std::move(name)) { setNonBlocking(fd); }
  ~PtyMaster() override { close(); }
  ReadResult readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) override {
    return readFd(fd_.load(), out, timeout, describe(),
                  [](int fd, std::span<std::uint8_t> buf) { return ::read(fd, buf.data(), buf.size()); });
  }
  void writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout) override {
    writeFd(fd_.load(), bytes, timeout, describe(),
            [](int fd, std::span<const std::uint8_t> buf) { return ::write(fd, buf.data(), buf.size()); });
  }
  void close() override {
    const int fd = fd_.exchange(-1);
    if (fd >= 0) ::close(fd);
  }
  std::string describe() const override { return "pty-master://" + name_; }

 private:
  std::atomic<int> fd_;
  std::string name_;
};

}  // namespace

SerialStream::SerialStream(const std::string& path, const SerialOptions& options) : fd_(-1), path_(path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw DeviceError("serial://" + path + ": cannot open: " + std::strerror(errno));
  try {
    makeRaw(fd, options, path);
  } catch (...) {
    ::close(fd);
    throw;
  }
  fd_ = fd;
}

SerialStream::~SerialStream() { close(); }

void SerialStream::close() {
  const int fd = fd_.exchange(-1);
  if (fd >= 0) ::close(fd);
}

ReadResult SerialStream::readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) {
  return readFd(fd_.load(), out, timeout, describe(),
                [](int fd, std::span<std::uint8_t> buf) { return ::read(fd, buf.data(), buf.size()); });
}

void SerialStream::writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds timeout) {
  writeFd(fd_.load(), bytes, timeout, describe(),
          [](int fd, std::span<const std::uint8_t> buf) { return ::write(fd, buf.data(), buf.size()); });
}

PtyPair openPty() {
  std::string path;
  const int master = openPtyMaster(path);
  return {std::make_unique<PtyMaster>(master, path), path};
}

int openPtyMaster(std::string& slave_path) {
  int master = -1, slave = -1;
  char name[256] = {0};
  if (::openpty(&master, &slave, name, nullptr, nullptr) != 0) {
    throw DeviceError(std::string("openpty: ") + std::strerror(errno));
  }
  // Raw mode on the slave so that the line discipline passes every byte through unchanged.
  termios tio{};
  ::tcgetattr(slave, &tio);
  ::cfmakeraw(&tio);
  ::tcsetattr(slave, TCSANOW, &tio);
  ::fcntl(master, F_SETFD, FD_CLOEXEC);
  ::close(slave);  // the driver opens it by path; the master keeps the pair alive
  slave_path = name;
  return master;
}

}  // namespace agv::devices::io
