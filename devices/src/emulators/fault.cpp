#include "agv/devices/emulators/fault.hpp"

namespace agv::devices::emulators {

void EmulatorHost::start(Acceptor acceptor, Session session) {
  stopping_ = false;
  thread_ = std::thread([this, acceptor = std::move(acceptor), session = std::move(session)] {
    while (!stopping_) {
      auto stream = acceptor(std::chrono::milliseconds(50));
      if (!stream) continue;
      ++connections_;
      try {
        session(*stream);
      } catch (const io::DeviceError&) {
        // the client went away; wait for the next one
      }
      stream->close();
    }
  });
}

void EmulatorHost::stop() {
  stopping_ = true;
  if (thread_.joinable()) thread_.join();
}

void EmulatorHost::inject(Fault fault, std::chrono::milliseconds duration) {
  std::lock_guard lock(mutex_);
  faults_.emplace_back(fault, duration);
}

std::vector<std::pair<Fault, std::chrono::milliseconds>> EmulatorHost::takeFaults() {
  std::lock_guard lock(mutex_);
  return std::exchange(faults_, {});
}

std::vector<std::uint8_t> EmulatorHost::garbage(std::size_t n, std::uint64_t& seed) {
  std::vector<std::uint8_t> junk(n);
  for (auto& b : junk) {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    b = static_cast<std::uint8_t>(seed >> 56);
    if (b == 0x02) b = 0x55;
  }
  return junk;
}

}  // namespace agv::devices::emulators
