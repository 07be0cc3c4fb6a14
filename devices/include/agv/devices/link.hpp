#pragma once

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <functional>
#include <span>
#include <string_view>
#include <thread>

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

/// Reconnect backoff: the first retry at once (a blip costs one connect), then min, 2 min,
/// 4 min, ... up to max; reset on success.
class Backoff {
 public:
  Backoff(std::chrono::milliseconds min, std::chrono::milliseconds max) : min_(min), max_(max) {}
  std::chrono::milliseconds next() {
    if (failures_++ == 0) return std::chrono::milliseconds(0);
    const auto now = next_;
    next_ = std::min(max_, next_ * 2);
    return std::min(now, max_);
  }
  void reset() {
    failures_ = 0;
    next_ = min_;
  }

 private:
  std::chrono::milliseconds min_, max_, next_ = min_;
  int failures_ = 0;
};

/// The clock a driver's link policy runs on: reconnect backoff, the request rate, how long a
/// reply may be in flight, how long a gap makes a stall. Empty: the steady clock. A lockstep
/// simulation passes its own (the world's time), so that the policy replays alike whatever the
/// machine's speed; waits for bytes are on the steady clock all the same.
using LinkClock = std::function<std::chrono::steady_clock::time_point()>;
inline std::chrono::steady_clock::time_point linkNow(const LinkClock& clock) {
  return clock ? clock() : std::chrono::steady_clock::now();
}

/// Waits for `until` (on the link clock: the next reconnect attempt, the next request a rate
/// limit allows) unless `deadline` (steady clock) comes first: then it waits for the deadline and
/// says false. A clock of its own does not advance while the driver sleeps: no wait then. Shared
/// by the drivers' poll loops, which must never block past the caller's deadline.
inline bool waitUntilBefore(const LinkClock& clock, std::chrono::steady_clock::time_point until,
                            std::chrono::steady_clock::time_point deadline) {
  if (linkNow(clock) >= until) return true;
  if (clock) return false;
  if (until >= deadline) {
    std::this_thread::sleep_until(deadline);
    return false;
  }
  std::this_thread::sleep_until(until);
  return true;
}

/// Reads from `stream` into `framer` until it yields a message or `deadline` passes (nothing
/// then). A deadline already passed still takes what the stream holds, without waiting. Shared by
/// the stream drivers; `Framer` has feed(span) and next() -> optional. Throws DeviceError when
/// the device closed the connection.
template <typename Framer>
auto readFramed(io::ByteStream& stream, Framer& framer, std::chrono::steady_clock::time_point deadline,
                std::span<std::uint8_t> buffer) -> decltype(framer.next()) {
  using std::chrono::milliseconds;
  while (true) {
    if (auto message = framer.next()) return message;
    const auto left = std::chrono::duration_cast<milliseconds>(deadline - std::chrono::steady_clock::now());
    const io::ReadResult r = stream.readSome(buffer, std::clamp(left, milliseconds(0), milliseconds(50)));
    if (r.status == io::ReadStatus::Closed) throw io::DeviceError(stream.describe() + ": connection closed by the device");
    if (r.status == io::ReadStatus::Ok) {
      framer.feed(buffer.first(r.bytes));
      continue;
    }
    if (left.count() <= 0) return framer.next();
  }
}

}  // namespace agv::devices
