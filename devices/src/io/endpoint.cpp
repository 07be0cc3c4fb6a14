#include "agv/devices/io/endpoint.hpp"

#include <charconv>
#include <stdexcept>

#include "agv/devices/io/serial_stream.hpp"
#include "agv/devices/io/tcp_stream.hpp"

namespace agv::devices::io {

namespace {

int parseInt(const std::string& uri, const std::string& what, const std::string& text, int min, int max) {
  int v = 0;
  const auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || p != text.data() + text.size() || v < min || v > max) {
    throw std::invalid_argument("endpoint '" + uri + "': " + what + " must be an integer in " + std::to_string(min) +
                                ".." + std::to_string(max) + ", got '" + text + "'");
  }
  return v;
}

}  // namespace

std::string Endpoint::str() const {
  if (kind == Kind::Tcp) return "tcp://" + host + ":" + std::to_string(port);
  const char* parity = serial.parity == Parity::None ? "none" : serial.parity == Parity::Even ? "even" : "odd";
  return "serial://" + path + "?baud=" + std::to_string(serial.baud) + "&parity=" + parity +
         "&data=" + std::to_string(serial.data_bits) + "&stop=" + std::to_string(serial.stop_bits);
}

Endpoint parseEndpoint(const std::string& uri, const SerialOptions& serial_defaults) {
  Endpoint e;
  if (uri.rfind("tcp://", 0) == 0) {
    const std::string rest = uri.substr(6);
    const auto colon = rest.rfind(':');
    if (colon == std::string::npos || colon == 0) {
      throw std::invalid_argument("endpoint '" + uri + "': expected tcp://HOST:PORT");
    }
    e.kind = Endpoint::Kind::Tcp;
    e.host = rest.substr(0, colon);
    if (e.host.size() > 2 && e.host.front() == '[' && e.host.back() == ']') e.host = e.host.substr(1, e.host.size() - 2);
    e.port = parseInt(uri, "port", rest.substr(colon + 1), 1, 65535);
    return e;
  }
  if (uri.rfind("serial://", 0) == 0) {
    e.kind = Endpoint::Kind::Serial;
    e.serial = serial_defaults;
    std::string rest = uri.substr(9);
    const auto q = rest.find('?');
    e.path = rest.substr(0, q);
    if (e.path.empty() || e.path[0] != '/') {
      throw std::invalid_argument("endpoint '" + uri + "': expected serial:///dev/NAME with an absolute device path");
    }
    if (q != std::string::npos) {
      std::string query = rest.substr(q + 1);
      std::size_t at = 0;
      while (at <= query.size()) {
        const auto amp = query.find('&', at);
        const std::string kv = query.substr(at, amp == std::string::npos ? std::string::npos : amp - at);
        at = amp == std::string::npos ? query.size() + 1 : amp + 1;
        if (kv.empty()) continue;
        const auto eq = kv.find('=');
        if (eq == std::string::npos) throw std::invalid_argument("endpoint '" + uri + "': option '" + kv + "' needs =VALUE");
        const std::string key = kv.substr(0, eq), value = kv.substr(eq + 1);
        if (key == "baud") {
          e.serial.baud = parseInt(uri, "baud", value, 50, 4000000);
        } else if (key == "parity") {
          if (value == "none" || value == "n") {
            e.serial.parity = Parity::None;
          } else if (value == "even" || value == "e") {
            e.serial.parity = Parity::Even;
          } else if (value == "odd" || value == "o") {
            e.serial.parity = Parity::Odd;
          } else {
            throw std::invalid_argument("endpoint '" + uri + "': parity must be none, even or odd, got '" + value + "'");
          }
        } else if (key == "data") {
          e.serial.data_bits = parseInt(uri, "data bits", value, 5, 8);
        } else if (key == "stop") {
          e.serial.stop_bits = parseInt(uri, "stop bits", value, 1, 2);
        } else {
          throw std::invalid_argument("endpoint '" + uri + "': unknown option '" + key +
                                      "' (known: baud, parity, data, stop)");
        }
      }
    }
    return e;
  }
  throw std::invalid_argument("endpoint '" + uri + "': expected tcp://HOST:PORT or serial:///dev/PATH");
}

std::unique_ptr<ByteStream> openEndpoint(const Endpoint& e, std::chrono::milliseconds timeout) {
  if (e.kind == Endpoint::Kind::Tcp) return TcpStream::connect(e.host, e.port, timeout);
  return std::make_unique<SerialStream>(e.path, e.serial);
}

}  // namespace agv::devices::io
