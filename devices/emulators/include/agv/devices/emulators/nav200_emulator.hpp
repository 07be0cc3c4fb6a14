#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "agv/devices/emulators/fault.hpp"
#include "agv/devices/io/tcp_stream.hpp"
#include "agv/devices/nav200/nav200_codec.hpp"

namespace agv::devices::emulators {

/// The true pose of the unit and how many reflectors it can see, at `time_s`.
struct PoseSample {
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
  int visible_reflectors = 8;
};
using PoseSource = std::function<PoseSample(double time_s)>;

struct Nav200EmulatorConfig {
  double position_noise_m = 0.005;    ///< standard deviation of x and y
  double heading_noise_rad = 0.002;
  double dropout_probability = 0.0;   ///< chance that a fix is reported invalid anyway
  int min_reflectors = 3;             ///< fewer visible: no fix (quality 0xFF)
  std::uint64_t seed = 1;
  std::uint16_t serial_number = 4711;
};

/// A NAV200 on TCP (serial-over-TCP) or on a pty: the frames, modes and replies of
/// PROTOCOLS.md section 2, poses from a pose source plus noise and dropouts, reflector layers
/// that can be uploaded and downloaded, and faults on demand.
class Nav200Emulator {
 public:
  Nav200Emulator(Nav200EmulatorConfig config, PoseSource source);
  ~Nav200Emulator();
  Nav200Emulator(const Nav200Emulator&) = delete;
  Nav200Emulator& operator=(const Nav200Emulator&) = delete;

  /// Serves on TCP; returns the port (0 picks a free one).
  int startTcp(const std::string& bind_address = "127.0.0.1", int port = 0);
  /// Serves on a new pty; returns the slave's path for the driver to open as a serial port.
  std::string startPty();
  void stop();

  void injectFault(Fault fault, std::chrono::milliseconds duration = std::chrono::milliseconds(0)) {
    host_.inject(fault, duration);
  }
  void setReflectors(std::uint8_t layer, std::vector<nav200::Reflector> reflectors);
  std::vector<nav200::Reflector> reflectors(std::uint8_t layer) const;
  std::uint8_t reflectorRadius(std::uint8_t layer) const;
  /// Restarts the noise sequence from `seed` before the next request (a lockstep simulation does
  /// so when its run begins, so that the noise does not depend on how long connecting took).
  void reseed(std::uint64_t seed) {
    reseed_value_ = seed;
    reseed_pending_ = true;
  }
  std::uint64_t posesSent() const { return poses_sent_; }
  std::uint64_t connections() const { return host_.connections(); }
  /// The clock fault durations are counted on (the world's time in lockstep).
  void setFaultClock(FaultSchedule::Clock clock) { host_.schedule().setClock(std::move(clock)); }
  /// A client is connected and no fault keeps the unit silent: a request now is answered.
  bool answering() const { return in_session_ && !host_.schedule().stalled() && !host_.schedule().down(); }
  /// The last vehicle speed received with a position request (mm/s; angular 65536/turn/s).
  std::int16_t lastSpeedX() const { return last_vx_; }

 private:
  void runSession(io::ByteStream& stream);
  nav200::Frame handle(const nav200::Frame& request);

  Nav200EmulatorConfig config_;
  PoseSource source_;
  EmulatorHost host_{"nav200 emulator"};
  std::atomic<bool> in_session_{false};
  std::unique_ptr<io::TcpListener> listener_;
  std::unique_ptr<io::ByteStream> pty_master_;
  mutable std::mutex mutex_;  // guards layers_ and radii_
  std::map<std::uint8_t, std::vector<nav200::Reflector>> layers_;
  std::map<std::uint8_t, std::uint8_t> radii_;
  std::atomic<std::uint64_t> poses_sent_{0};
  std::atomic<std::int16_t> last_vx_{0};
  std::atomic<bool> reseed_pending_{false};
  std::atomic<std::uint64_t> reseed_value_{0};
  std::chrono::steady_clock::time_point started_;
  // Session state (the serving thread only).
  char mode_ = 'S';
  std::size_t upload_cursor_ = 0;
  bool download_started_ = false;
  std::uint64_t rng_ = 1;
};

}  // namespace agv::devices::emulators
