// agv-devtool: looks at device traffic. `sopas-decode FILE` decodes every SOPAS telegram of a
// packet capture (the JSON format of shared/data/sick) and prints one JSON object per telegram.

#include <cstdio>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <limits>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include <csignal>
#include <thread>

#include <CLI/CLI.hpp>

#include "agv/cli/usage.hpp"

#include "agv/devices/emulators/lms151_emulator.hpp"
#include "agv/devices/emulators/motor_emulator.hpp"
#include "agv/devices/emulators/nav200_emulator.hpp"
#include "agv/devices/io/endpoint.hpp"
#include "agv/devices/motor/motor_driver.hpp"
#include "agv/devices/nav200/nav200_driver.hpp"
#include "agv/devices/sick/lms151_driver.hpp"
#include "agv/devices/sick/lms_scan.hpp"
#include "agv/devices/sick/sopas.hpp"
#include "capture_file.hpp"

namespace {

using namespace agv::devices::sick;
using json = nlohmann::ordered_json;

constexpr const char* kDescription = R"(agv-devtool: device protocol tool of agvd

  agv-devtool sopas-decode FILE          decode every SOPAS telegram (CoLa A or B) of a packet capture
  agv-devtool capture-extract FILE DIR   write each payload of a capture to DIR/NNNN.bin (fuzz seeds)
  agv-devtool probe URI lms151|nav200|motor [--count N] [--dialect A|B] [--timeout S]
                                         talk to a device (or an emulator), print what it reads
  agv-devtool emulate lms151|nav200|motor [--listen URI]
                                         run a standalone emulator until interrupted
                                         (URI tcp://HOST:PORT, or pty for nav200 and motor))";

constexpr const char* kFooter = R"(FILE is a JSON array of packets whose elements carry _source.layers.tcp["tcp.payload"] as
colon-separated hex (the format of shared/data/sick). One JSON object per telegram is printed on
its own line: {"dialect":"A"|"B","type":"sSN","name":"LMDscandata",...}, with "scan" for scan
data; a telegram that cannot be decoded prints {"error":"...","offset":N} and decoding goes on.
Exit status: 0 all decoded, 1 some telegrams had errors, 2 bad usage or unreadable file.

probe prints one JSON object per reading (a scan, a pose, the motor feedback) and exits 1 if the
device gave no reading within the timeout (default 5 s). emulate prints one JSON line with the
address it serves ({"emulate":"lms151","listen":"tcp://127.0.0.1:2111"}) and then serves: the
LMS151 sees a round room of 5 m radius, the NAV200 stands at (1, 2) heading 0, the motor board
turns its simulated wheels.
'agv-devtool SUBCOMMAND --help' shows the arguments of one subcommand.)";

constexpr int kUsageStatus = 2;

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

int captureExtract(const std::string& file, const std::string& dir) {
  const auto packets = agv::devices::tools::loadCapture(file);
  std::filesystem::create_directories(dir);
  for (const auto& p : packets) {
    char name[32];
    std::snprintf(name, sizeof name, "%04zu.bin", p.index);
    std::ofstream out(std::filesystem::path(dir) / name, std::ios::binary);
    out.write(reinterpret_cast<const char*>(p.bytes.data()), static_cast<std::streamsize>(p.bytes.size()));
    if (!out) throw std::runtime_error(dir + "/" + name + ": write failed");
  }
  std::cout << json{{"command", "capture-extract"}, {"payloads", packets.size()}, {"dir", dir}}.dump() << '\n';
  return 0;
}

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct ProbeArgs {
  std::string uri, kind, dialect = "A";
  long count = 5, timeout = 5;
};

struct EmulateArgs {
  std::string kind, listen = "tcp://127.0.0.1:0";
};

int probe(const ProbeArgs& args) {
  const std::string& uri = args.uri;
  const std::string& kind = args.kind;
  const long count = args.count;
  const auto timeout = std::chrono::seconds(args.timeout);
  agv::devices::io::parseEndpoint(uri);  // a bad URI is a usage error, said before anything else
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  long got = 0;
  std::string last_error;
  if (kind == "lms151") {
    agv::devices::sick::Lms151Config c;
    c.endpoint = uri;
    const std::string& dialect = args.dialect;
    if (dialect != "A" && dialect != "B") throw UsageError("--dialect must be A or B");
    c.dialect = dialect == "A" ? Dialect::ColaA : Dialect::ColaB;
    agv::devices::sick::Lms151Driver d(c);
    while (got < count && std::chrono::steady_clock::now() < deadline) {
      const auto s = d.poll(std::chrono::milliseconds(100));
      if (!s) continue;
      ++got;
      float lo = std::numeric_limits<float>::infinity(), hi = 0;
      std::size_t echoes = 0;
      for (float r : s->ranges_m) {
        if (!std::isfinite(r)) continue;
        ++echoes;
        lo = std::min(lo, r);
        hi = std::max(hi, r);
      }
      std::cout << json{{"device", "lms151"}, {"scanCounter", s->scan_counter}, {"beams", s->ranges_m.size()},
                        {"echoes", echoes}, {"minRangeM", echoes ? lo : 0.0f}, {"maxRangeM", hi},
                        {"angleMinDeg", s->angle_min_rad * 180 / 3.141592653589793},
                        {"scanPeriodS", s->scan_period_s}, {"link", std::string(agv::devices::toString(d.state()))}}
                       .dump()
                << std::endl;
    }
    last_error = d.lastError();
    d.shutdown();
  } else if (kind == "nav200") {
    agv::devices::nav200::Nav200Config c;
    c.endpoint = uri;
    agv::devices::nav200::Nav200Driver d(c);
    while (got < count && std::chrono::steady_clock::now() < deadline) {
      const auto p = d.poll(std::chrono::milliseconds(200));
      if (!p) continue;
      ++got;
      std::cout << json{{"device", "nav200"}, {"xM", p->x_m}, {"yM", p->y_m}, {"headingRad", p->heading_rad},
                        {"quality", p->quality}, {"reflectors", p->reflectors}, {"valid", p->valid}}
                       .dump()
                << std::endl;
    }
    last_error = d.lastError();
  } else if (kind == "motor") {
    agv::devices::motor::MotorConfig c;
    c.endpoint = uri;
    agv::devices::motor::MotorDriver d(c);
    while (got < count && std::chrono::steady_clock::now() < deadline) {
      const auto m = d.poll();
      if (!m) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        continue;
      }
      ++got;
      std::cout << json{{"device", "motor"}, {"leftSpeedMS", m->left_speed_m_s}, {"rightSpeedMS", m->right_speed_m_s},
                        {"leftCounts", m->left_counts}, {"rightCounts", m->right_counts}, {"faults", m->faults},
                        {"enabled", m->enabled}, {"watchdogTripped", m->watchdog_tripped}}
                       .dump()
                << std::endl;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    last_error = d.lastError();
    d.shutdown();
  } else {
    throw UsageError("unknown device kind '" + kind + "' (expected lms151, nav200 or motor)");
  }
  if (got < count) {
    std::cerr << "agv-devtool: error: " << got << " of " << count << " readings from " << uri << " within "
              << timeout.count() << " s" << (last_error.empty() ? "" : ": " + last_error) << '\n';
    return 1;
  }
  return 0;
}

std::atomic<bool> g_stop{false};

int emulate(const EmulateArgs& args) {
  const std::string& kind = args.kind;
  const std::string& listen = args.listen;
  std::signal(SIGINT, [](int) { g_stop = true; });
  std::signal(SIGTERM, [](int) { g_stop = true; });
  std::string host = "127.0.0.1";
  int port = 0;
  const bool pty = listen == "pty";
  if (!pty) {
    if (listen.rfind("tcp://", 0) != 0) throw UsageError("--listen must be tcp://HOST:PORT or pty");
    const std::string rest = listen.substr(6);
    const auto colon = rest.rfind(':');
    if (colon == std::string::npos) throw UsageError("--listen must be tcp://HOST:PORT or pty");
    host = rest.substr(0, colon);
    char* end = nullptr;
    port = static_cast<int>(std::strtol(rest.c_str() + colon + 1, &end, 10));
    if (*end != '\0' || port < 0 || port > 65535) throw UsageError("--listen port must be 0..65535");
  }
  using namespace agv::devices::emulators;
  std::string address;
  std::unique_ptr<Lms151Emulator> lms;
  std::unique_ptr<Nav200Emulator> nav;
  std::unique_ptr<MotorEmulator> motor;
  if (kind == "lms151") {
    if (pty) throw UsageError("the LMS151 speaks TCP only");
    Lms151EmulatorConfig c;
    c.bind_address = host;
    c.port = port;
    lms = std::make_unique<Lms151Emulator>(c, [](const ScanRequest& r, std::vector<float>& ranges, std::vector<float>&) {
      std::fill(ranges.begin(), ranges.begin() + static_cast<std::ptrdiff_t>(r.beams), 5.0f);
    });
    address = "tcp://" + host + ":" + std::to_string(lms->start());
  } else if (kind == "nav200") {
    nav = std::make_unique<Nav200Emulator>(Nav200EmulatorConfig{}, [](double) { return PoseSample{1.0, 2.0, 0.0, 6}; });
    address = pty ? "serial://" + nav->startPty() : "tcp://" + host + ":" + std::to_string(nav->startTcp(host, port));
  } else if (kind == "motor") {
    motor = std::make_unique<MotorEmulator>();
    address = pty ? "serial://" + motor->startRtuPty() + "?baud=115200&parity=none"
                  : "tcp://" + host + ":" + std::to_string(motor->startTcp(host, port));
  } else {
    throw UsageError("unknown device kind '" + kind + "' (expected lms151, nav200 or motor)");
  }
  std::cout << json{{"emulate", kind}, {"listen", address}}.dump() << std::endl;
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  return 0;
}



}  // namespace

int main(int argc, char** argv) {
  CLI::App app(kDescription, "agv-devtool");
  app.footer(kFooter);
  app.require_subcommand(1);
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);  // the last one counts

  std::string decode_file;
  CLI::App* decode = app.add_subcommand("sopas-decode", "decode every SOPAS telegram (CoLa A or B) of a packet capture");
  decode->add_option("FILE", decode_file, "packet capture (JSON, the format of shared/data/sick)")->required();
  decode->footer("Exit status: 0 all decoded, 1 some telegrams had errors, 2 bad usage or unreadable file.");

  std::string extract_file, extract_dir;
  CLI::App* extract =
      app.add_subcommand("capture-extract", "write each payload of a capture to DIR/NNNN.bin (fuzz seeds)");
  extract->add_option("FILE", extract_file, "packet capture (JSON)")->required();
  extract->add_option("DIR", extract_dir, "directory to write (created if missing)")->required();

  ProbeArgs probe_args;
  CLI::App* probe_cmd =
      app.add_subcommand("probe", "talk to a device (or an emulator), print one JSON object per reading");
  probe_cmd->add_option("URI", probe_args.uri, "tcp://HOST:PORT or serial://DEVICE?baud=...")->required();
  probe_cmd->add_option("KIND", probe_args.kind, "lms151, nav200 or motor")->required();
  probe_cmd->add_option("--count", probe_args.count, "readings to wait for (1..1000000)")
      ->type_name("N")->check(agv::cli::integerIn(1, 1000000))->capture_default_str();
  probe_cmd->add_option("--dialect", probe_args.dialect, "lms151: CoLa A or B")
      ->type_name("A|B")->capture_default_str();
  probe_cmd->add_option("--timeout", probe_args.timeout, "seconds to wait for them (1..3600)")
      ->type_name("S")->check(agv::cli::integerIn(1, 3600))->capture_default_str();
  probe_cmd->footer("Exit status: 0 all readings came, 1 fewer within the timeout, 2 bad usage.");

  EmulateArgs emulate_args;
  CLI::App* emulate_cmd = app.add_subcommand("emulate", "run a standalone emulator until interrupted");
  emulate_cmd->add_option("KIND", emulate_args.kind, "lms151, nav200 or motor")->required();
  emulate_cmd->add_option("--listen", emulate_args.listen, "tcp://HOST:PORT, or pty for nav200 and motor")
      ->type_name("URI")->capture_default_str();
  emulate_cmd->footer(
      "Prints one JSON line with the address it serves, then serves until SIGINT or SIGTERM: the LMS151\n"
      "sees a round room of 5 m radius, the NAV200 stands at (1, 2) heading 0, the motor board turns\n"
      "its simulated wheels.");

  if (argc < 2) {
    std::cout << app.help();
    return kUsageStatus;
  }
  const std::string command = argv[1];
  try {
    try {
      app.parse(argc, argv);
    } catch (const CLI::CallForHelp&) {
      std::cout << app.help();  // the selected subcommand's, if there is one
      return 0;
    } catch (const CLI::ParseError& e) {
      throw UsageError(agv::cli::usageMessage(app, e, command, {.subcommands = true, .short_options = false}));
    }
    if (decode->parsed()) return sopasDecode(decode_file);
    if (probe_cmd->parsed()) return probe(probe_args);
    if (emulate_cmd->parsed()) return emulate(emulate_args);
    if (extract->parsed()) return captureExtract(extract_file, extract_dir);
    throw UsageError("unknown subcommand '" + command + "'");
  } catch (const UsageError& e) {
    std::cerr << "agv-devtool: error: " << e.what() << " (run 'agv-devtool --help')\n";
  } catch (const std::exception& e) {
    std::cerr << "agv-devtool: error: " << e.what() << '\n';
  }
  return kUsageStatus;
}
