#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "agv/devices/io/byte_stream.hpp"
#include "agv/devices/link.hpp"
#include "agv/devices/sick/lms151_protocol.hpp"
#include "agv/devices/sick/lms_scan.hpp"

namespace agv::devices::sick {

struct Lms151Config {
  std::string endpoint = "tcp://127.0.0.1:2111";
  Dialect dialect = Dialect::ColaA;
  double frequency_hz = 25.0;    ///< 25 or 50
  double resolution_deg = 0.25;  ///< 0.25 or 0.5
  bool rssi = false;             ///< ask for RSSI1 (8-bit remission)
  std::uint32_t password = kAuthorizedClientPassword;
  std::chrono::milliseconds connect_timeout{1000};
  std::chrono::milliseconds reply_timeout{1000};
  std::chrono::milliseconds ready_timeout{15000};  ///< polling STlms until it reports measurement
  std::chrono::milliseconds backoff_min{100};
  std::chrono::milliseconds backoff_max{1000};  ///< devices on the vehicle's own network
  double stall_periods = 3.0;      ///< a gap longer than this many scan periods: Stalled
  double reconnect_periods = 25.0;  ///< stalled this long: reconnect
  LinkClock clock;  ///< the link policy's clock (empty: steady); see link.hpp
};

/// One scan in SI units, in the sensor frame with x straight ahead: the LMS's -45..225 deg
/// become -135..135 deg. A beam without an echo has range +infinity.
struct LaserScan {
  std::vector<float> ranges_m;
  std::vector<float> intensities;  ///< RSSI where sent, else empty
  double angle_min_rad = 0.0;
  double angle_increment_rad = 0.0;
  double scan_period_s = 0.04;
  std::uint32_t device_time_us = 0;  ///< time since device start-up at the first beam
  std::uint16_t scan_counter = 0;
  std::uint16_t telegram_counter = 0;
  std::chrono::steady_clock::time_point received;
};

/// Converts a decoded LMDscandata into a LaserScan (DIST1, and RSSI1 if present).
std::optional<LaserScan> toLaserScan(const ScanData& data, std::string& error);

/// The LMS151 driver: runs the start-up sequence a real client runs (SetAccessMode,
/// mLMPsetscancfg with the applied values checked, LMDscandatacfg, LMCstartmeas, STlms polled
/// until ready, Run, sEN LMDscandata 1), then delivers scans. It reconnects with backoff after
/// any failure and marks the link stalled after a gap of more than three scan periods.
/// Synchronous: call poll() from one thread.
class Lms151Driver {
 public:
  using StreamFactory = std::function<std::unique_ptr<io::ByteStream>()>;
  explicit Lms151Driver(Lms151Config config);
  Lms151Driver(Lms151Config config, StreamFactory factory);
  ~Lms151Driver();

  /// Keeps the link alive for up to `timeout` and returns the first scan that arrives.
  std::optional<LaserScan> poll(std::chrono::milliseconds timeout);
  /// Stops the stream (sEN LMDscandata 0) and closes the link.
  void shutdown();

  LinkState state() const { return state_; }
  const std::string& lastError() const { return last_error_; }
  struct Stats {
    std::uint64_t scans = 0;
    std::uint64_t connects = 0;
    std::uint64_t failures = 0;
    std::uint64_t decode_errors = 0;
  };
  const Stats& stats() const { return stats_; }
  const ScanConfig& appliedConfig() const { return applied_; }

 private:
  void connectAndStart();
  void fail(const std::string& why);
  Telegram transact(const Telegram& request, const char* reply_type);
  std::optional<Telegram> readTelegram(std::chrono::steady_clock::time_point deadline);
  std::chrono::milliseconds scanPeriod() const;

  Lms151Config config_;
  StreamFactory factory_;
  std::unique_ptr<io::ByteStream> stream_;
  SopasFramer framer_;
  Backoff backoff_;
  LinkState state_ = LinkState::Down;
  std::string last_error_;
  Stats stats_;
  ScanConfig applied_;
  std::chrono::steady_clock::time_point next_attempt_{};
  std::chrono::steady_clock::time_point last_scan_{};
};

}  // namespace agv::devices::sick
