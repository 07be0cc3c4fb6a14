#include "agv/server/log.hpp"

#include <chrono>
#include <cstdio>

namespace agv::server {

std::int64_t wallClockMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void Logger::log(const std::string& level, const std::string& message, const nlohmann::json& fields) {
  std::string line;
  if (json_) {
    nlohmann::json j = {{"timeMs", wallClockMs()}, {"level", level}, {"message", message}};
    if (fields.is_object()) {
      for (const auto& [key, value] : fields.items()) j[key] = value;
    }
    line = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } else {
    line = "agvd: " + (level == "info" ? std::string() : level + ": ") + message;
  }
  std::lock_guard lock(mutex_);
  std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
}

}  // namespace agv::server
