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
#include "agv/devices/nav200/nav200_codec.hpp"

namespace agv::devices::nav200 {

struct Nav200Config {
  /// serial:///dev/ttyS0 (19200 8E1 unless the URI says otherwise) or tcp://host:port
  std::string endpoint = "serial:///dev/ttyS0";
  std::uint8_t layer = 0;
  std::uint8_t reflector_radius = 45;  ///< as Player sends it (0.45 m reflectors -> 45)
  std::uint8_t sliding_mean = 4;       ///< P N: measurements averaged
  std::uint8_t nearest_reflectors = 8; ///< P C
  std::int32_t min_radius_mm = 1000;   ///< P O action radii
  std::int32_t max_radius_mm = 30000;
  double rate_hz = 8.0;                ///< position requests per second (at most)
  std::chrono::milliseconds connect_timeout{1000};
  std::chrono::milliseconds reply_timeout{500};
  std::chrono::milliseconds backoff_min{100};
  std::chrono::milliseconds backoff_max{1000};  ///< devices on the vehicle's own network
  int max_missed_replies = 3;          ///< this many missing replies in a row: Stalled, then reconnect
  LinkClock clock;  ///< the link policy's clock (empty: steady); see link.hpp
};

/// A pose in SI units. `valid` is false when the unit reports no fix (quality 0xFE/0xFF).
struct Nav200Pose {
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
  std::uint8_t quality = 0;
  std::uint8_t reflectors = 0;
  bool valid = false;
  std::chrono::steady_clock::time_point received;
};

/// The NAV200 driver: standby, reflector radius, positioning with a sliding mean, nearest-N
/// reflectors and action radii, then position requests carrying the vehicle's current speed at up
/// to rate_hz. Reconnects with backoff. Reflector layers can be uploaded and downloaded.
/// Synchronous: one thread calls poll() and the other methods.
class Nav200Driver {
 public:
  using StreamFactory = std::function<std::unique_ptr<io::ByteStream>()>;
  explicit Nav200Driver(Nav200Config config);
  Nav200Driver(Nav200Config config, StreamFactory factory);
  ~Nav200Driver();

  /// Speed sent with the next position requests (vehicle frame, m/s and rad/s).
  void setVehicleSpeed(double vx_m_s, double vy_m_s, double omega_rad_s);
  /// Keeps the link up for up to `timeout`; returns a pose when one was requested and answered.
  /// Never waits past `timeout`: with 0 it sends a request when the rate allows, or takes the
  /// reply to the one in flight, and returns at once (a reconnect excepted: see VehicleIo).
  std::optional<Nav200Pose> poll(std::chrono::milliseconds timeout);
  /// Reads every reflector of `layer` from the unit (upload mode), then resumes positioning.
  std::vector<Reflector> uploadReflectors(std::uint8_t layer);
  /// Writes `reflectors` into `layer` (download mode), then resumes positioning.
  void downloadReflectors(std::uint8_t layer, const std::vector<Reflector>& reflectors);
  void shutdown();

  LinkState state() const { return state_; }
  const std::string& lastError() const { return last_error_; }
  struct Stats {
    std::uint64_t poses = 0;
    std::uint64_t invalid_poses = 0;
    std::uint64_t connects = 0;
    std::uint64_t failures = 0;
    std::uint64_t missed_replies = 0;
  };
  const Stats& stats() const { return stats_; }

 private:
  void connectAndStart();
  void enterPositioningMode();
  void fail(const std::string& why);
  /// Sends `request` and returns the reply; throws ProtocolError on an error reply or timeout.
  Frame transact(const Frame& request, char expected_mode);
  std::optional<Frame> readFrame(std::chrono::steady_clock::time_point deadline);
  void ensureConnected();

  Nav200Config config_;
  StreamFactory factory_;
  std::unique_ptr<io::ByteStream> stream_;
  Framer framer_;
  Backoff backoff_;
  LinkState state_ = LinkState::Down;
  std::string last_error_;
  Stats stats_;
  std::int16_t vx_mm_s_ = 0, vy_mm_s_ = 0, omega_ = 0;
  int missed_in_row_ = 0;
  std::chrono::steady_clock::time_point next_attempt_{};
  std::chrono::steady_clock::time_point next_request_{};
  bool in_flight_ = false;  ///< a position request sent, its reply not yet read
  std::chrono::steady_clock::time_point reply_deadline_{};
};

}  // namespace agv::devices::nav200
