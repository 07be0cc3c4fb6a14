#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "agv/sim/scenario.hpp"

namespace agv::server {

/// Reads a scenario (or site) file; a map named in it is relative to the file. `seed` feeds
/// "generate" and "random" entries that do not name their own.
sim::Scenario loadScenario(const std::filesystem::path& file, std::uint32_t seed = 1);
/// The same from JSON text; `where` names it in errors, `base_dir` resolves map files.
sim::Scenario parseScenario(const std::string& json_text, const std::string& where,
                       const std::filesystem::path& base_dir, std::uint32_t seed = 1);

}  // namespace agv::server

namespace agv::server {

/// Where a real vehicle's devices are (URIs as the drivers take them).
struct DeviceUris {
  std::string lms151, nav200, motor;
};

/// A site file for real devices (agvd --config): the scenario format, each vehicle with
/// "devices": {"lms151": URI, "nav200": URI, "motor": URI}. Refused with the key when one is
/// missing or not a URI the drivers know.
struct SiteConfig {
  sim::Scenario site;
  std::vector<DeviceUris> devices;  ///< one per vehicle
};
SiteConfig loadSiteConfig(const std::filesystem::path& file);

}  // namespace agv::server
