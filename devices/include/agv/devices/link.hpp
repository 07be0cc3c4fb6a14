#pragma once

#include <algorithm>
#include <chrono>
#include <string_view>

#include "agv/devices/io/byte_stream.hpp"

namespace agv::devices {

/// State of a driver's link to its device.
enum class LinkState {
  Connecting,  ///< opening the transport or running the start-up sequence
  Up,          ///< data flowing
  Stalled,     ///< connected, but no data for longer than expected
  Down,        ///< failed; waiting to reconnect (with backoff)
};
std::string_view toString(LinkState s);

/// The device answered, but not as the protocol says (a refused login, an unexpected reply, a
/// reply that never came). Drivers reconnect after it, like after a DeviceError.
class ProtocolError : public io::DeviceError {
 public:
  using io::DeviceError::DeviceError;
};

/// Exponential reconnect backoff: min, 2 min, 4 min, ... up to max; reset on success.
class Backoff {
 public:
  Backoff(std::chrono::milliseconds min, std::chrono::milliseconds max) : min_(min), max_(max), next_(min) {}
  std::chrono::milliseconds next() {
    const auto now = next_;
    next_ = std::min(max_, next_ * 2);
    return now;
  }
  void reset() { next_ = min_; }

 private:
  std::chrono::milliseconds min_, max_, next_;
};

}  // namespace agv::devices
