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
