#include "agv/devices/emulators/fault.hpp"

namespace agv::devices::emulators {

std::optional<Fault> parseFault(std::string_view name) {
  for (Fault f : {Fault::CloseConnection, Fault::Stall, Fault::Garbage, Fault::CorruptChecksum}) {
    if (toString(f) == name) return f;
  }
  return std::nullopt;
}

std::string_view toString(Fault f) {
  switch (f) {
    case Fault::CloseConnection: return "disconnect";
    case Fault::Stall: return "stall";
    case Fault::Garbage: return "garbage";
    case Fault::CorruptChecksum: return "corrupt";
  }
  return "unknown";
}

FaultSchedule::FaultSchedule() {
  const auto t0 = std::chrono::steady_clock::now();
  clock_ = [t0] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
}

void FaultSchedule::setClock(Clock clock) {
  std::lock_guard lock(mutex_);
  clock_ = std::move(clock);
}

double FaultSchedule::now() const {
  Clock clock;
  {
    std::lock_guard lock(mutex_);
    clock = clock_;
  }
  return clock();
}

void FaultSchedule::start(Fault fault, std::chrono::milliseconds duration) {
  const double until = now() + std::chrono::duration<double>(duration).count();
  switch (fault) {
    case Fault::CloseConnection: down_until_ = until; break;
    case Fault::Stall: stall_until_ = until; break;
    case Fault::Garbage: garbage_until_ = until; break;
    case Fault::CorruptChecksum: corrupt_until_ = until; break;
  }
}

void EmulatorHost::start(Acceptor acceptor, Session session, Listening listening) {
  worker_ = io::Worker(name_, [this, acceptor = std::move(acceptor), session = std::move(session),
                               listening = std::move(listening)](std::stop_token stop) {
    stop_ = stop;
    bool open = true;
    while (!stop.stop_requested()) {
      if (schedule_.down()) {  // switched off: connecting is refused until the fault ends
        if (open && listening) listening(false);
        open = false;
        io::sleepFor(stop, std::chrono::milliseconds(5));
        continue;
      }
      if (!open && listening) {
        try {
          listening(true);
        } catch (const io::DeviceError&) {  // the port is taken meanwhile: try again shortly
          io::sleepFor(stop, std::chrono::milliseconds(50));
          continue;
        }
      }
      open = true;
      auto stream = acceptor(std::chrono::milliseconds(50));
      if (!stream) continue;
      ++connections_;
      try {
        session(*stream);
      } catch (const io::DeviceError&) {
        // the client went away; wait for the next one
      }
      if (schedule_.down() && listening) {  // refuse before the client sees the close and retries
        listening(false);
        open = false;
      }
      stream->close();
    }
  });
}

void EmulatorHost::stop() { worker_.stop(); }

void EmulatorHost::inject(Fault fault, std::chrono::milliseconds duration) {
  schedule_.start(fault, duration);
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
