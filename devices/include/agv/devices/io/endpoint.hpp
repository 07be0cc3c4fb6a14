#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "agv/devices/io/byte_stream.hpp"

namespace agv::devices::io {

enum class Parity { None, Even, Odd };

struct SerialOptions {
  int baud = 19200;
  Parity parity = Parity::Even;
  int data_bits = 8;
  int stop_bits = 1;
};

/// A device address: `tcp://host:port` or `serial:///dev/ttyS0?baud=19200&parity=even&data=8&stop=1`.
struct Endpoint {
  enum class Kind { Tcp, Serial } kind = Kind::Tcp;
  std::string host;  ///< Tcp
  int port = 0;      ///< Tcp
  std::string path;  ///< Serial: device path
  SerialOptions serial;
  std::string str() const;
};

/// Parses an endpoint URI; throws std::invalid_argument saying what is wrong and where.
/// `serial_defaults` fill what the URI leaves out (the NAV200 default is 19200 8E1).
Endpoint parseEndpoint(const std::string& uri, const SerialOptions& serial_defaults = {});

/// Opens (connects) the endpoint; throws DeviceError if that fails within `timeout`.
std::unique_ptr<ByteStream> openEndpoint(const Endpoint& endpoint, std::chrono::milliseconds timeout);

}  // namespace agv::devices::io
