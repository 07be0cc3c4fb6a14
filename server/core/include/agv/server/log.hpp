#pragma once

#include <cstdint>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>

namespace agv::server {

/// agvd's log on stderr, one line per entry: "agvd: [LEVEL: ]MESSAGE" as text, or with
/// --log-format json one JSON object {"timeMs", "level", "message", ...fields}. Thread-safe.
class Logger {
 public:
  explicit Logger(bool json = false) : json_(json) {}
  bool json() const { return json_; }
  /// `level`: "info", "warning" or "error". `fields` (an object) go into the JSON line only.
  void log(const std::string& level, const std::string& message, const nlohmann::json& fields = nlohmann::json::object());

 private:
  bool json_;
  std::mutex mutex_;
};

/// Milliseconds since the Unix epoch (the wall clock).
std::int64_t wallClockMs();

}  // namespace agv::server
