#include "capture_file.hpp"

#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace agv::devices::tools {

namespace {

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

std::vector<CapturedPayload> loadCapture(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open file for reading");
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error(file.string() + ": not valid JSON at byte " + std::to_string(e.byte) + ": " + e.what());
  }
  if (!doc.is_array()) throw std::runtime_error(file.string() + ": expected a JSON array of packets");
  std::vector<CapturedPayload> out;
  for (std::size_t i = 0; i < doc.size(); ++i) {
    const auto* tcp = &doc[i];
    for (const char* key : {"_source", "layers", "tcp"}) {
      if (!tcp->is_object() || !tcp->contains(key)) {
        tcp = nullptr;
        break;
      }
      tcp = &(*tcp)[key];
    }
    if (tcp == nullptr || !tcp->is_object() || !tcp->contains("tcp.payload")) continue;
    const auto& payload = (*tcp)["tcp.payload"];
    if (!payload.is_string()) {
      throw std::runtime_error(file.string() + ": packet " + std::to_string(i) + ": tcp.payload is not a string");
    }
    CapturedPayload p;
    p.index = i;
    const std::string hex = payload.get<std::string>();
    for (std::size_t k = 0; k < hex.size();) {
      if (hex[k] == ':') {
        ++k;
        continue;
      }
      const int hi = hexValue(hex[k]);
      const int lo = k + 1 < hex.size() ? hexValue(hex[k + 1]) : -1;
      if (hi < 0 || lo < 0) {
        throw std::runtime_error(file.string() + ": packet " + std::to_string(i) +
                                 ": bad hex in tcp.payload at character " + std::to_string(k));
      }
      p.bytes.push_back(static_cast<std::uint8_t>(hi * 16 + lo));
      k += 2;
    }
    if (tcp->contains("Timestamps") && (*tcp)["Timestamps"].contains("tcp.time_relative")) {
      const auto& t = (*tcp)["Timestamps"]["tcp.time_relative"];
      if (t.is_string()) p.time_s = std::stod(t.get<std::string>());
    }
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace agv::devices::tools
