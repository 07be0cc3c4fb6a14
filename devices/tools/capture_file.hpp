#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

namespace agv::devices::tools {

/// One TCP payload of a capture: the bytes and the time relative to the first packet.
struct CapturedPayload {
  std::vector<std::uint8_t> bytes;
  double time_s = 0.0;
  std::size_t index = 0;  ///< position in the capture's array
};

/// Reads a capture in the format of shared/data/sick: a JSON array whose elements carry
/// `_source.layers.tcp["tcp.payload"]` as colon-separated hex. Elements without a payload are
/// skipped. Throws std::runtime_error naming the file and element on malformed input.
std::vector<CapturedPayload> loadCapture(const std::filesystem::path& file);

}  // namespace agv::devices::tools
