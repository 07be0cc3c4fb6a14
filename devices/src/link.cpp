#include "agv/devices/link.hpp"

namespace agv::devices {

std::string_view toString(LinkState s) {
  switch (s) {
    case LinkState::Connecting: return "connecting";
    case LinkState::Up: return "up";
    case LinkState::Stalled: return "stalled";
    case LinkState::Down: return "down";
  }
  return "unknown";
}

}  // namespace agv::devices
