// agv-devtool: looks at device traffic. `sopas-decode FILE` decodes every SOPAS telegram of a
// packet capture (the JSON format of shared/data/sick) and prints one JSON object per telegram.

#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "agv/devices/sick/lms_scan.hpp"
#include "agv/devices/sick/sopas.hpp"
#include "capture_file.hpp"

namespace {

using namespace agv::devices::sick;
using json = nlohmann::ordered_json;

constexpr const char* kUsage = R"(agv-devtool: device protocol tool of agvd

Usage:
  agv-devtool sopas-decode FILE   decode every SOPAS telegram (CoLa A or B) of a packet capture

FILE is a JSON array of packets whose elements carry _source.layers.tcp["tcp.payload"] as
colon-separated hex (the format of shared/data/sick). One JSON object per telegram is printed on
its own line: {"dialect":"A"|"B","type":"sSN","name":"LMDscandata",...}, with "scan" for scan
data; a telegram that cannot be decoded prints {"error":"...","offset":N} and decoding goes on.
Exit status: 0 all decoded, 1 some telegrams had errors, 2 bad usage or unreadable file.
)";

std::string hex(std::span<const std::uint8_t> bytes) {
  std::string out;
  char buf[4];
  for (std::uint8_t b : bytes) {
    std::snprintf(buf, sizeof buf, "%02x", b);
    out += buf;
  }
  return out;
}

json channelJson(const ScanChannel& c) {
  return {{"name", c.name},       {"scale", c.scale},        {"offset", c.offset},
          {"startAngleDeg", c.startAngleDeg()}, {"stepDeg", c.stepDeg()}, {"values", c.values}};
}

json scanJson(const ScanData& s) {
  json channels16 = json::array(), channels8 = json::array();
  for (const ScanChannel& c : s.channels16) channels16.push_back(channelJson(c));
  for (const ScanChannel& c : s.channels8) channels8.push_back(channelJson(c));
  json j = {{"version", s.version},
            {"deviceNumber", s.device_number},
            {"serialNumber", s.serial_number},
            {"deviceStatus", {s.device_status[0], s.device_status[1]}},
            {"telegramCounter", s.telegram_counter},
            {"scanCounter", s.scan_counter},
            {"timeSinceStartupUs", s.time_since_startup_us},
            {"timeOfTransmissionUs", s.time_of_transmission_us},
            {"scanFrequencyHz", s.scanFrequencyHz()},
            {"measurementFrequency", s.measurement_frequency},
            {"encoders", s.encoders.size()},
            {"channels16", channels16},
            {"channels8", channels8},
            {"time", s.time ? json(s.time->iso8601()) : json(nullptr)}};
  if (s.device_name) j["deviceName"] = *s.device_name;
  if (s.comment) j["comment"] = *s.comment;
  return j;
}

int sopasDecode(const std::string& file) {
  const auto packets = agv::devices::tools::loadCapture(file);
  std::size_t errors = 0;
  for (const auto& packet : packets) {
    std::span<const std::uint8_t> rest(packet.bytes);
    std::size_t offset = 0;
    while (!rest.empty()) {
      const FrameResult r = decodeFrame(rest);
      json line;
      if (r.status == FrameStatus::NeedMore) {
        line = {{"error", "truncated telegram: " + std::to_string(rest.size()) + " bytes without an end"},
                {"offset", offset}, {"packet", packet.index}};
        std::cout << line.dump() << '\n';
        ++errors;
        break;
      }
      if (r.status == FrameStatus::Error) {
        line = {{"error", r.error.message}, {"offset", offset + r.error.offset}, {"packet", packet.index}};
        ++errors;
      } else {
        const Telegram& t = r.telegram;
        line = {{"dialect", std::string(toString(t.dialect))}, {"type", t.type}, {"name", t.name},
                {"packet", packet.index}, {"timeS", packet.time_s}};
        if (t.type == "sFA") {
          if (const auto code = sopasErrorCode(t)) {
            line["errorCode"] = *code;
            line["errorName"] = std::string(sopasErrorName(*code));
          }
        } else if (t.name == "LMDscandata" && (t.type == "sSN" || t.type == "sRA")) {
          DecodeError error;
          if (const auto scan = decodeScanData(t, error)) {
            line["scan"] = scanJson(*scan);
          } else {
            line = {{"error", error.message}, {"offset", offset + error.offset}, {"packet", packet.index},
                    {"type", t.type}, {"name", t.name}};
            ++errors;
          }
        } else if (!t.args.empty()) {
          line["args"] = t.dialect == Dialect::ColaA ? std::string(t.args.begin(), t.args.end()) : hex(t.args);
        }
      }
      std::cout << line.dump() << '\n';
      // After an error go on at the next position where a telegram decodes.
      std::size_t step = r.consumed;
      if (r.status == FrameStatus::Error) {
        step = 1;
        while (step < rest.size() &&
               (rest[step] != 0x02 || decodeFrame(rest.subspan(step)).status != FrameStatus::Ok)) {
          ++step;
        }
      }
      rest = rest.subspan(std::min(step, rest.size()));
      offset += step;
    }
  }
  std::cout.flush();
  return errors == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  try {
    if (command == "sopas-decode") {
      if (argc != 3) {
        std::cerr << "agv-devtool: error: sopas-decode takes one FILE\n";
        return 2;
      }
      return sopasDecode(argv[2]);
    }
    std::cerr << "agv-devtool: error: unknown subcommand '" << command << "' (run 'agv-devtool --help')\n";
  } catch (const std::exception& e) {
    std::cerr << "agv-devtool: error: " << e.what() << '\n';
  }
  return 2;
}
