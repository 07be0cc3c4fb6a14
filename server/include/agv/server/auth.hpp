#pragma once

#include <optional>
#include <string>

namespace agv::server {

/// Roles, weakest first: viewer < operator < admin.
int roleRank(const std::string& role);
/// SHA-256 of `text`, lowercase hex (how API keys are stored).
std::string sha256Hex(const std::string& text);
/// A new random API key: "agv_" and 40 hex digits (160 bits from the OS's generator).
std::string newApiKey();

}  // namespace agv::server
