#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <thread>

#include "agv/devices/io/endpoint.hpp"
#include "agv/devices/io/memory_stream.hpp"
#include "agv/devices/io/serial_stream.hpp"
#include "agv/devices/io/tcp_stream.hpp"

using namespace agv::devices::io;
using namespace std::chrono_literals;

TEST_CASE("endpoint URIs parse, with defaults and clear errors", "[devices][io]") {
  const Endpoint tcp = parseEndpoint("tcp://world:2111");
  CHECK(tcp.kind == Endpoint::Kind::Tcp);
  CHECK(tcp.host == "world");
  CHECK(tcp.port == 2111);
  CHECK(tcp.str() == "tcp://world:2111");
  CHECK(parseEndpoint("tcp://[::1]:502").host == "::1");

  const Endpoint nav = parseEndpoint("serial:///dev/ttyS0", SerialOptions{19200, Parity::Even, 8, 1});
  CHECK(nav.kind == Endpoint::Kind::Serial);
  CHECK(nav.path == "/dev/ttyS0");
  CHECK(nav.serial.baud == 19200);
  CHECK(nav.serial.parity == Parity::Even);
  const Endpoint motor = parseEndpoint("serial:///dev/ttyUSB1?baud=115200&parity=none&stop=2");
  CHECK(motor.serial.baud == 115200);
  CHECK(motor.serial.parity == Parity::None);
  CHECK(motor.serial.stop_bits == 2);
  CHECK(motor.str() == "serial:///dev/ttyUSB1?baud=115200&parity=none&data=8&stop=2");

  CHECK_THROWS_WITH(parseEndpoint("udp://x:1"), Catch::Contains("expected tcp://HOST:PORT or serial:///dev/PATH"));
  CHECK_THROWS_WITH(parseEndpoint("tcp://host"), Catch::Contains("expected tcp://HOST:PORT"));
  CHECK_THROWS_WITH(parseEndpoint("tcp://host:99999"), Catch::Contains("port must be an integer in 1..65535"));
  CHECK_THROWS_WITH(parseEndpoint("serial://ttyS0"), Catch::Contains("absolute device path"));
  CHECK_THROWS_WITH(parseEndpoint("serial:///dev/ttyS0?parity=mark"), Catch::Contains("parity must be none, even or odd"));
  CHECK_THROWS_WITH(parseEndpoint("serial:///dev/ttyS0?speed=9600"), Catch::Contains("unknown option 'speed'"));
}

TEST_CASE("memory streams carry bytes both ways and report close", "[devices][io]") {
  auto [a, b] = makeMemoryPair();
  const std::vector<std::uint8_t> hello{'h', 'i'};
  a->writeAll(hello, 100ms);
  std::uint8_t buf[8];
  ReadResult r = b->readSome(buf, 100ms);
  REQUIRE(r.status == ReadStatus::Ok);
  CHECK(r.bytes == 2);
  CHECK(b->readSome(buf, 10ms).status == ReadStatus::Timeout);
  a->close();
  CHECK(b->readSome(buf, 10ms).status == ReadStatus::Closed);
  CHECK_THROWS_AS(b->writeAll(hello, 10ms), DeviceError);
}

TEST_CASE("TCP on loopback: connect, exchange, peer close, refused connection", "[devices][io]") {
  TcpListener listener("127.0.0.1", 0);
  REQUIRE(listener.port() > 0);
  std::unique_ptr<TcpStream> server;
  std::thread accept([&] { server = listener.accept(2000ms); });
  auto client = TcpStream::connect("localhost", listener.port(), 1000ms);
  accept.join();
  REQUIRE(server);
  std::vector<std::uint8_t> big(1 << 20, 0xAB);
  std::thread writer([&] { client->writeAll(big, 5000ms); });
  std::size_t got = 0;
  std::uint8_t buf[65536];
  while (got < big.size()) {
    const ReadResult r = server->readSome(buf, 2000ms);
    REQUIRE(r.status == ReadStatus::Ok);
    got += r.bytes;
  }
  writer.join();
  CHECK(got == big.size());
  client->close();
  CHECK(server->readSome(buf, 1000ms).status == ReadStatus::Closed);
  const int port = listener.port();
  listener.close();
  CHECK_THROWS_WITH(TcpStream::connect("127.0.0.1", port, 500ms), Catch::Contains("cannot connect"));
  CHECK_THROWS_WITH(TcpStream::connect("no-such-host.invalid", 1, 500ms), Catch::Contains("cannot resolve"));
}

TEST_CASE("a socket connected to itself is told apart from a real connection", "[devices][io]") {
  // What a reconnect loop can hit while its server is down: the kernel gives the connecting
  // socket the very port it connects to, TCP's simultaneous open joins it to itself, and the
  // server can no longer listen there. Made here on purpose by binding that port first.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  socklen_t len = sizeof a;
  REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0);
  REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  CHECK(isConnectedToItself(fd));
  CHECK_THROWS_WITH(TcpListener("127.0.0.1", ntohs(a.sin_port)), Catch::Contains("in use"));
  ::close(fd);

  TcpListener listener("127.0.0.1", 0);
  std::unique_ptr<TcpStream> server;
  std::thread accept([&] { server = listener.accept(2000ms); });
  const int client = ::socket(AF_INET, SOCK_STREAM, 0);
  a.sin_port = htons(static_cast<std::uint16_t>(listener.port()));
  REQUIRE(::connect(client, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  accept.join();
  CHECK_FALSE(isConnectedToItself(client));
  CHECK_FALSE(isConnectedToItself(-1));
  ::close(client);
}

TEST_CASE("a serial port on a pty: 19200 8E1, bytes pass unchanged", "[devices][io]") {
  PtyPair pty = openPty();
  SerialStream port(pty.slave_path, SerialOptions{19200, Parity::Even, 8, 1});
  std::vector<std::uint8_t> all(256);
  for (int i = 0; i < 256; ++i) all[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i);
  port.writeAll(all, 1000ms);
  std::vector<std::uint8_t> seen;
  std::uint8_t buf[512];
  while (seen.size() < all.size()) {
    const ReadResult r = pty.master->readSome(buf, 1000ms);
    REQUIRE(r.status == ReadStatus::Ok);
    seen.insert(seen.end(), buf, buf + r.bytes);
  }
  CHECK(seen == all);  // raw mode: no CR/LF translation, no flow control bytes eaten
  pty.master->writeAll(all, 1000ms);
  seen.clear();
  while (seen.size() < all.size()) {
    const ReadResult r = port.readSome(buf, 1000ms);
    REQUIRE(r.status == ReadStatus::Ok);
    seen.insert(seen.end(), buf, buf + r.bytes);
  }
  CHECK(seen == all);
  CHECK_THROWS_WITH(SerialStream("/dev/nonexistent", SerialOptions{}), Catch::Contains("/dev/nonexistent: cannot open"));
  CHECK_THROWS_WITH(SerialStream(pty.slave_path, SerialOptions{12345, Parity::None, 8, 1}),
                    Catch::Contains("unsupported baud rate 12345"));
}
