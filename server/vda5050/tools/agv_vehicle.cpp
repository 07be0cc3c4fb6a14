// agv-vehicle: one vehicle's navigation loop (drivers, localization, mapping, D* Lite, follower:
// the units agvd runs) on the vehicle, as a VDA 5050 2.0.0 AGV over MQTT. With --sim it drives a
// simulated vehicle of a site (its own world and device emulators on loopback).
#include <CLI/CLI.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "agv/cli/usage.hpp"
#include "agv/server/site.hpp"
#include "agv/sim/scenario_file.hpp"
#include "agv/sim/sim_control.hpp"
#include "agv/vda5050/agv.hpp"
#include "agv/vehicle/runtime.hpp"

#ifndef AGV_SOURCE_DIR
#define AGV_SOURCE_DIR "."
#endif

namespace {

using namespace agv;
namespace fs = std::filesystem;

std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop = true; }

constexpr const char* kAbout = R"(agv-vehicle: one vehicle's loop as a VDA 5050 2.0.0 AGV over MQTT

Usage:
  agv-vehicle --broker tcp://HOST:1883 --manufacturer M --serial S --site FILE [--vehicle ID]
              [--devices lms151=URI,nav200=URI,motor=URI]
  agv-vehicle --sim [--site FILE] [--vehicle ID] [--seed N] --broker URL --manufacturer M --serial S

It takes orders (nodes with positions in the site map's frame, metres; free navigation between
released nodes with its own D* Lite), order updates and the instant actions cancelOrder,
startPause, stopPause, stateRequest and factsheetRequest on
uagv/v2/M/S/{order,instantActions}, and publishes state (every event, every second while
driving), visualization (10 Hz), connection (ONLINE/OFFLINE retained, CONNECTIONBROKEN as the
last will) and factsheet. mapId is the site file's name without .json (agvd's name of the site
map), or --map-id.

Without --sim the site file gives the map, the start pose and the devices of --vehicle (as agvd
--config reads them); --devices replaces those URIs (tcp://HOST:PORT, and for the motor
rtu:/dev/ttyUSB0:115200 too). With --sim the vehicle and its devices are simulated: by default
agv-1 of docker/scenarios/warehouse.json. Stops on SIGINT/SIGTERM (OFFLINE published).
Exit status: 0 stopped by a signal, 2 bad usage or site, 1 the devices did not come up.)";

struct Args {
  std::string broker = "tcp://127.0.0.1:1883";
  std::string manufacturer = "agvd", serial;
  std::string interface_name = "uagv";
  std::string site;
  std::string vehicle;
  std::string devices;
  std::string map_id;
  bool sim = false;
  std::uint32_t seed = 1;
  double state_interval_s = 1.0;
};

/// "lms151=URI,nav200=URI,motor=URI" into `d`; throws naming the bad part.
void parseDevices(const std::string& text, server::DeviceUris& d) {
  std::size_t at = 0;
  while (at < text.size()) {
    const std::size_t comma = text.find(',', at);
    const std::string part = text.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
    const std::size_t eq = part.find('=');
    if (eq == std::string::npos) throw std::invalid_argument("--devices: '" + part + "' is not DEVICE=URI");
    const std::string name = part.substr(0, eq), uri = part.substr(eq + 1);
    if (name == "lms151") {
      d.lms151 = uri;
    } else if (name == "nav200") {
      d.nav200 = uri;
    } else if (name == "motor") {
      d.motor = uri;
    } else {
      throw std::invalid_argument("--devices: '" + name + "' is not a device (lms151, nav200, motor)");
    }
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
}

int run(const Args& args) {
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  std::signal(SIGPIPE, SIG_IGN);
  const std::string site_file = !args.site.empty() ? args.site : std::string(AGV_SOURCE_DIR) + "/docker/scenarios/warehouse.json";
  server::SiteDescription site;
  std::unique_ptr<server::SimControl> sim;
  std::size_t index = 0;
  const auto pick = [&](const std::vector<std::string>& names) {
    if (args.vehicle.empty()) return std::size_t{0};
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == args.vehicle) return i;
    }
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    throw server::SiteError(site_file + ": no vehicle '" + args.vehicle + "' (" + list + ")");
  };
  if (args.sim) {
    sim::Scenario scenario = server::loadScenario(site_file, args.seed);
    std::vector<std::string> names;
    for (const auto& v : scenario.vehicles) names.push_back(v.name);
    const std::size_t i = pick(names);
    // This vehicle alone in its world: the others are other processes.
    scenario.vehicles = {scenario.vehicles[i]};
    sim::SimulatedSite simulated = sim::startSimulatedSite(scenario, fs::path(site_file).stem().string(), args.seed);
    sim = std::move(simulated.control);
    site = std::move(simulated.site);
  } else {
    if (args.site.empty()) throw std::invalid_argument("--site is required without --sim (the map, the start pose and the devices)");
    site = server::loadSiteFile(site_file);
    std::vector<std::string> names;
    for (const auto& v : site.vehicles) names.push_back(v.name);
    index = pick(names);
    if (!args.devices.empty()) parseDevices(args.devices, site.vehicles[index].devices);
  }
  const std::string name = site.vehicles[index].name;
  server::AgentConfig config = server::agentConfig(site, index, planner::Algorithm::DStarLite);
  config.log = [name](const std::string& line) { std::cerr << "agv-vehicle " << name << ": " << line << std::endl; };
  server::VehicleRuntime vehicle(name, config);
  vehicle.start();

  vda5050::MqttOptions mqtt;
  mqtt.broker = vda5050::parseBrokerUrl(args.broker);
  mqtt.client_id = args.manufacturer + "-" + args.serial;
  vda5050::AgvOptions o;
  o.identity.interface_name = args.interface_name;
  o.identity.manufacturer = args.manufacturer;
  o.identity.serial_number = args.serial;
  o.map_id = args.map_id.empty() ? site.name : args.map_id;
  o.state_interval_driving_s = args.state_interval_s;
  o.factsheet.speed_max_m_s = site.vehicles[index].body.max_speed_m_s;
  o.factsheet.length_m = site.vehicles[index].body.length_m;
  o.factsheet.width_m = site.vehicles[index].body.width_m;
  vda5050::Agv agv(vehicle, mqtt, o);
  agv.start();
  std::cerr << "agv-vehicle: " << name << " as " << o.identity.topic("") << " on " << args.broker << " (map '" << o.map_id << "'"
            << (args.sim ? ", simulated" : "") << ")" << std::endl;
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  agv.stop();
  vehicle.stop();
  if (sim) sim->stop();
  std::cerr << "agv-vehicle: stopped" << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app(kAbout, "agv-vehicle");
  Args args;
  app.add_option("--broker", args.broker, "MQTT broker, tcp://HOST:PORT (default tcp://127.0.0.1:1883)");
  app.add_option("--manufacturer", args.manufacturer, "VDA 5050 manufacturer (topic level; default agvd)");
  app.add_option("--serial", args.serial, "VDA 5050 serial number (topic level; default the vehicle's name)");
  app.add_option("--interface", args.interface_name, "VDA 5050 interface name (first topic level; default uagv)");
  app.add_option("--site", args.site, "site file (default with --sim: docker/scenarios/warehouse.json)");
  app.add_option("--vehicle", args.vehicle, "the site's vehicle to run (default its first)");
  app.add_option("--devices", args.devices, "device URIs: lms151=URI,nav200=URI,motor=URI (default the site file's)");
  app.add_option("--map-id", args.map_id, "the mapId of its positions (default the site file's name without .json: agvd's map name)");
  app.add_flag("--sim", args.sim, "a simulated vehicle: its own world and device emulators");
  app.add_option("--seed", args.seed, "simulation seed (default 1)");
  app.add_option("--state-interval", args.state_interval_s, "seconds between states while driving (default 1)")
      ->check(CLI::Range(0.05, 30.0));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << kAbout << "\n\n" << app.help("", CLI::AppFormatMode::Sub);
    return 0;
  } catch (const CLI::ParseError& e) {
    std::cerr << "agv-vehicle: " << agv::cli::usageMessage(app, e, argc > 1 ? argv[1] : "", {}) << " (see --help)" << std::endl;
    return 2;
  }
  try {
    if (args.serial.empty()) args.serial = args.vehicle.empty() ? "agv-1" : args.vehicle;
    for (const std::string* level : {&args.manufacturer, &args.serial, &args.interface_name}) {
      if (level->empty() || level->find_first_of("/+#") != std::string::npos) {
        std::cerr << "agv-vehicle: '" << *level << "' cannot be a topic level (empty, or with /, + or #)" << std::endl;
        return 2;
      }
    }
    return run(args);
  } catch (const std::invalid_argument& e) {
    std::cerr << "agv-vehicle: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "agv-vehicle: " << e.what() << std::endl;
    return 2;
  }
}
