#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "agv/devices/emulators/fault.hpp"
#include "agv/devices/io/tcp_stream.hpp"
#include "agv/devices/sick/lms151_protocol.hpp"

namespace agv::devices::emulators {

/// What a scan source is asked for: the beams of one scan in the sensor frame (x ahead, angles
/// counter-clockwise) at `time_s` since the emulator started.
struct ScanRequest {
  double time_s = 0.0;
  double angle_min_rad = 0.0;
  double angle_increment_rad = 0.0;
  std::size_t beams = 0;
};

/// Fills one range per beam in metres (<= 0 or non-finite: no echo) and optionally intensities.
using ScanSource = std::function<void(const ScanRequest&, std::vector<float>& ranges_m,
                                      std::vector<float>& intensities)>;

struct Lms151EmulatorConfig {
  std::string bind_address = "127.0.0.1";
  int port = 0;  ///< 0: any free port
  std::uint32_t serial_number = 0x0114097A;
  std::uint32_t password = sick::kAuthorizedClientPassword;
  std::chrono::milliseconds ready_delay{100};  ///< LMCstartmeas until STlms reports 7
  double max_range_m = 20.0;                   ///< LMS151: 50 m at 10% reflectivity; 20 m typical here
  /// false: scans stream at the configured frequency on the wall clock. true: one scan per
  /// triggerScan() (a lockstep simulation clock decides when the mirror has turned once).
  bool triggered = false;
  /// When the mirror's first turn ends after start(), as a fraction of the scan period (0 to 1):
  /// the streamed scans come at start + (phase + k) periods, as the mirror turns whether a scan
  /// is sent or not. The scanners of a site are not in step; in one process their emulators
  /// would be unless told (Site spreads them).
  double phase = 0.0;
};

/// An LMS151 on TCP: accepts CoLa A and CoLa B on its port and answers each request in its own
/// dialect, runs the start-up sequence as the device does (refusing a bad password and
/// unauthorised writes with sFA), and streams sSN LMDscandata at the configured frequency from
/// the scan source once measurement runs and the stream is enabled. One client at a time.
class Lms151Emulator {
 public:
  Lms151Emulator(Lms151EmulatorConfig config, ScanSource source);
  ~Lms151Emulator();
  Lms151Emulator(const Lms151Emulator&) = delete;
  Lms151Emulator& operator=(const Lms151Emulator&) = delete;

  /// Starts listening and serving in a thread; returns the port.
  int start();
  void stop();
  int port() const { return port_; }
  void injectFault(Fault fault, std::chrono::milliseconds duration = std::chrono::milliseconds(0)) {
    host_.inject(fault, duration);
  }

  /// With `triggered`: the next scan, taken at `time_s` of the simulation, goes out as soon as the
  /// stream runs (at most one is pending). Says whether it will go out: a client streams and no
  /// fault keeps the device silent (a lockstep loop then knows whether to wait for it). A scan
  /// that will not go out is not queued either, so that a fault injected just before the trigger
  /// holds it back whatever the serving thread was doing at that moment (the run replays alike).
  bool triggerScan(double time_s) {
    const bool goes_out = streaming_ && !host_.schedule().stalled() && !host_.schedule().down();
    trigger_time_s_ = time_s;
    if (goes_out) trigger_pending_ = true;
    return goes_out;
  }
  /// The clock fault durations are counted on (the world's time in lockstep).
  void setFaultClock(FaultSchedule::Clock clock) { host_.schedule().setClock(std::move(clock)); }
  bool scanPending() const { return trigger_pending_; }
  std::uint64_t scansSent() const { return scans_sent_; }
  std::uint64_t connections() const { return host_.connections(); }
  bool streaming() const { return streaming_; }

 private:
  void runSession(io::ByteStream& stream);
  /// When the mirror ends a turn at `frequency` (1/100 Hz): the first time at or `after` t, or
  /// the last at or before it (the first turn's end if none has ended yet).
  std::chrono::steady_clock::time_point turnEnd(std::chrono::steady_clock::time_point t, double frequency, bool after) const;

  Lms151EmulatorConfig config_;
  ScanSource source_;
  std::unique_ptr<io::TcpListener> listener_;
  EmulatorHost host_{"lms151 emulator"};
  std::atomic<int> port_{0};
  std::atomic<std::uint64_t> scans_sent_{0};
  std::atomic<bool> streaming_{false};
  std::atomic<bool> trigger_pending_{false};
  std::atomic<double> trigger_time_s_{0.0};
  std::chrono::steady_clock::time_point started_;
};

}  // namespace agv::devices::emulators
