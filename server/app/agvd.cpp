// agvd: the fleet server. Owns the vehicles (their drivers and navigation loops), the maps and
// the missions (SQLite), and serves the REST API and the browser UI on one port.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include "agv/cli/usage.hpp"
#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "agv/db/database.hpp"
#include "agv/db/key_store.hpp"
#include "agv/db/map_store.hpp"
#include "agv/db/mission_store.hpp"
#include "agv/db/station_store.hpp"
#include "agv/server/api.hpp"
#include "agv/server/auth.hpp"
#include "agv/planner/inflation.hpp"
#include "agv/server/fleet.hpp"
#include "agv/server/site_map.hpp"
#include "agv/server/http_server.hpp"
#include "agv/server/log.hpp"
#include "agv/server/site.hpp"
#include "agv/server/static_files.hpp"
#include "agv/server/stream.hpp"
#include "agv/sim/scenario_file.hpp"
#include "agv/sim/sim_control.hpp"
#include "agv/vda5050/master.hpp"

#ifndef AGV_SOURCE_DIR
#define AGV_SOURCE_DIR "."
#endif

extern char** environ;

namespace {

using namespace agv;
namespace fs = std::filesystem;

constexpr const char* kUsage = R"(agvd: navigation and fleet server for automatic guided vehicles

Usage:
  agvd [--sim] [--site FILE.json] [options]     a simulated site (the default)
  agvd --config SITE.json [options]             real vehicles: device URIs in the site file

Options:
  --port N           HTTP port (default 8080; 0 picks a free one)
  --bind ADDR        address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)
  --data-dir DIR     where the database (agvd.db) and admin.key live (default ./agvd-data)
  --web-root DIR     the browser UI's files (default: web/ of the source tree)
  --site FILE        the simulated site (default docker/scenarios/warehouse.json)
  --seed N           noise seed of the simulated devices (default 1)
  --traffic on|off   traffic control among the vehicles: claims, waits, yields, parking (default on)
  --assign length|cost  rank the idle vehicles for a mission by their path's cost plus the expected
                     waiting, from a search that stops at the best (cost, the default), or by its
                     metres from a field of the whole map per mission (length; docs/api.md)
  --broker URL       the MQTT broker of the site's VDA 5050 vehicles (default tcp://127.0.0.1:1883)
  --vda5050          with --sim: every vehicle an agv-vehicle process (VDA 5050 over MQTT) behind a
                     Mosquitto that agvd starts on a free loopback port (unless --broker is given)
  --vda5050-timeout S  a VDA 5050 vehicle silent this long (no state, no visualization) is offline (default 10)
  --reassign-offline S a mission whose vehicle is offline this long is queued again for another (default 60; 0 never)
  --log-format F     text (default) or json, on stderr
  --tls-cert FILE    serve https and wss with this PEM certificate (chain) ...
  --tls-key FILE     ... and this PEM private key (both or neither; without them plain HTTP)
  --http-threads N   I/O threads of the network layer (default: the number of cores)
  --api-workers N    threads for API requests that use the database (default 2)
  --max-connections N  connections open at once; the next gets 503 (default 10000)
  --header-timeout S   a request header must arrive within S seconds (default 10)
  --idle-timeout S     keep-alive connections idle longer are closed (default 60)
  --write-timeout S    writes that do not finish within S seconds close the connection (default 30)
  --help             this text

On first start the admin key is AGV_ADMIN_KEY when that is set; otherwise one is generated,
printed once and written to DATA-DIR/admin.key (mode 0600). Every API route but /healthz needs
a key: Authorization: Bearer KEY. The API is described at /api/v1/openapi.json.
)";

volatile std::sig_atomic_t g_stop = 0;
extern "C" void onSignal(int) { g_stop = 1; }

std::int64_t nowMs() { return server::wallClockMs(); }

using server::Logger;

struct Args {
  bool sim = true;
  std::string config;
  std::string site = std::string(AGV_SOURCE_DIR) + "/docker/scenarios/warehouse.json";
  int port = 8080;
  std::string bind = "127.0.0.1";
  std::string data_dir = "agvd-data";
  std::string web_root = std::string(AGV_SOURCE_DIR) + "/web";
  std::string log_format = "text";
  bool traffic = true;
  bool assign_by_cost = false;
  std::uint32_t seed = 1;
  std::string tls_cert, tls_key;
  int http_threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  int api_workers = 2;
  int max_connections = 10000;
  double header_timeout_s = 10, idle_timeout_s = 60, write_timeout_s = 30;
  std::string broker;  ///< empty: tcp://127.0.0.1:1883, or the one agvd starts for --vda5050
  bool vda5050 = false;
  double vda5050_timeout_s = 10;
  double reassign_offline_s = 60;
};

double parseSeconds(const std::string& flag, const std::string& v) {
  std::size_t used = 0;
  double x = 0;
  try {
    x = std::stod(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || !(x >= 0.05 && x <= 3600)) {
    throw std::invalid_argument(flag + " must be a number of seconds 0.05..3600, got '" + v + "'");
  }
  return x;
}

int parseInt(const std::string& flag, const std::string& v, int lo, int hi) {
  std::size_t used = 0;
  long n = 0;
  try {
    n = std::stol(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || n < lo || n > hi) {
    throw std::invalid_argument(flag + " must be a whole number " + std::to_string(lo) + ".." + std::to_string(hi) + ", got '" + v + "'");
  }
  return static_cast<int>(n);
}

Args parse(int argc, char** argv) {
  Args a;
  CLI::App app("agvd: navigation and fleet server for automatic guided vehicles", "agvd");
  app.set_help_flag();  // --help prints kUsage (main)
  app.allow_extras(false);
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);  // the last one counts
  // --sim and --config choose the site; the later of them counts, as the arguments are read.
  app.add_flag_callback("--sim", [&a] { a.sim = true; })->trigger_on_parse();
  app.add_option_function<std::string>("--config", [&a](const std::string& v) {
    a.config = v;
    a.sim = false;
  })->trigger_on_parse();
  app.add_option("--site", a.site);
  app.add_option("--bind", a.bind);
  app.add_option("--data-dir", a.data_dir);
  app.add_option("--web-root", a.web_root);
  app.add_option("--tls-cert", a.tls_cert);
  app.add_option("--tls-key", a.tls_key);
  app.add_option("--log-format", a.log_format);
  app.add_option("--broker", a.broker);
  app.add_flag("--vda5050", a.vda5050);
  std::string traffic = "on";
  app.add_option("--traffic", traffic);
  std::string assign = "cost";
  app.add_option("--assign", assign);
  // Numbers as text, checked below with agvd's own messages.
  std::map<std::string, std::string> numbers;
  for (const char* flag : {"--port", "--seed", "--http-threads", "--api-workers", "--max-connections", "--header-timeout",
                           "--idle-timeout", "--write-timeout", "--vda5050-timeout", "--reassign-offline"}) {
    app.add_option(flag, numbers[flag]);
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    throw std::invalid_argument(cli::usageMessage(app, e, {}, {.stray_is_option = true}));
  }
  if (traffic != "on" && traffic != "off") throw std::invalid_argument("--traffic must be on or off, got '" + traffic + "'");
  a.traffic = traffic == "on";
  if (assign != "length" && assign != "cost") throw std::invalid_argument("--assign must be length or cost, got '" + assign + "'");
  a.assign_by_cost = assign == "cost";
  const auto given = [&](const char* flag) { return app.count(flag) > 0; };
  if (given("--port")) a.port = parseInt("--port", numbers["--port"], 0, 65535);
  if (given("--seed")) a.seed = static_cast<std::uint32_t>(parseInt("--seed", numbers["--seed"], 0, 2147483647));
  if (given("--http-threads")) a.http_threads = parseInt("--http-threads", numbers["--http-threads"], 1, 256);
  if (given("--api-workers")) a.api_workers = parseInt("--api-workers", numbers["--api-workers"], 1, 64);
  if (given("--max-connections")) a.max_connections = parseInt("--max-connections", numbers["--max-connections"], 1, 1000000);
  if (given("--header-timeout")) a.header_timeout_s = parseSeconds("--header-timeout", numbers["--header-timeout"]);
  if (given("--idle-timeout")) a.idle_timeout_s = parseSeconds("--idle-timeout", numbers["--idle-timeout"]);
  if (given("--write-timeout")) a.write_timeout_s = parseSeconds("--write-timeout", numbers["--write-timeout"]);
  if (given("--vda5050-timeout")) a.vda5050_timeout_s = parseSeconds("--vda5050-timeout", numbers["--vda5050-timeout"]);
  if (given("--reassign-offline")) {
    a.reassign_offline_s = numbers["--reassign-offline"] == "0" ? 0.0 : parseSeconds("--reassign-offline", numbers["--reassign-offline"]);
  }
  if (a.vda5050 && !a.sim) throw std::invalid_argument("--vda5050 goes with --sim (a real site names its VDA 5050 vehicles in its file)");
  if (!a.broker.empty()) vda5050::parseBrokerUrl(a.broker);  // refused now, with why, not at the first vehicle
  if (a.log_format != "text" && a.log_format != "json") throw std::invalid_argument("--log-format must be text or json");
  if (a.tls_cert.empty() != a.tls_key.empty()) throw std::invalid_argument("--tls-cert and --tls-key go together");
  return a;
}

std::chrono::milliseconds millis(double seconds) { return std::chrono::milliseconds(static_cast<long>(seconds * 1000)); }

/// The admin key on first start (or AGV_ADMIN_KEY, whenever set).
void ensureAdminKey(db::KeyStore& keys, const fs::path& data_dir, Logger& log) {
  if (const char* env = std::getenv("AGV_ADMIN_KEY"); env && *env) {
    const std::string hash = server::sha256Hex(env);
    if (!keys.findActive(hash)) keys.add("admin (AGV_ADMIN_KEY)", "admin", hash, nowMs());
    log.log("info", "admin key: the one in AGV_ADMIN_KEY");
    return;
  }
  if (keys.countActiveAdmins() > 0) {
    log.log("info", "admin key: in " + (data_dir / "admin.key").string() + " (written on first start)");
    return;
  }
  const std::string key = server::newApiKey();
  const fs::path file = data_dir / "admin.key";
  {
    std::ofstream out(file);
    if (!out) throw std::runtime_error(file.string() + ": cannot write the admin key");
    out << key << '\n';
  }
  ::chmod(file.c_str(), 0600);
  keys.add("admin", "admin", server::sha256Hex(key), nowMs());
  std::cout << "agvd: admin key (shown once, also in " << file.string() << "): " << key << std::endl;
}

/// The site's map and stations in the database (once per map name).
std::int64_t storeSite(db::MapStore& maps, const server::SiteDescription& site) {
  std::vector<db::Station> stations;
  for (const auto& st : site.stations) stations.push_back({st.name, st.pose.x, st.pose.y, st.pose.theta, 0});
  return maps.ensureSiteMap(site.name, site.map.width(), site.map.height(), site.map.resolution(), site.map.origin().x,
                            site.map.origin().y, site.map.costs(), stations, nowMs());
}

/// A child process (posix_spawn), SIGTERM then SIGKILL when it goes.
class ChildProcess {
 public:
  ChildProcess(const std::string& program, const std::vector<std::string>& args) {
    std::vector<std::string> all{program};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (posix_spawn(&pid_, program.c_str(), nullptr, nullptr, argv.data(), environ) != 0) {
      throw std::runtime_error("cannot start " + program);
    }
  }
  ~ChildProcess() {
    ::kill(pid_, SIGTERM);
    for (int i = 0; i < 300; ++i) {
      if (::waitpid(pid_, nullptr, WNOHANG) == pid_) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
  }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

 private:
  pid_t pid_ = -1;
};

/// This program's path (for agv-vehicle beside it).
std::string selfPath() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("agvd") : p.string();
}

/// Mosquitto (Debian's /usr/sbin/mosquitto) on a free loopback port with its own config in
/// `dir`; `url` gets its address.
std::unique_ptr<ChildProcess> startMosquitto(const fs::path& dir, std::string& url) {
  fs::create_directories(dir);
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
  const int port = ntohs(a.sin_port);
  ::close(s);
  const fs::path conf = dir / "mosquitto.conf";
  std::ofstream(conf) << "listener " << port << " 127.0.0.1\nallow_anonymous true\npersistence false\nlog_dest stderr\nlog_type error\n";
  auto p = std::make_unique<ChildProcess>("/usr/sbin/mosquitto", std::vector<std::string>{"-c", conf.string()});
  for (int i = 0; i < 500; ++i) {  // until it listens
    const int c = ::socket(AF_INET, SOCK_STREAM, 0);
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    const bool up = ::connect(c, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    ::close(c);
    if (up) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  url = "tcp://127.0.0.1:" + std::to_string(port);
  return p;
}

/// The VDA 5050 master's counters as Prometheus text.
std::string vda5050Metrics(const vda5050::MasterCounters& c, bool connected) {
  std::ostringstream out;
  const std::pair<const char*, std::pair<const char*, std::uint64_t>> counters[] = {
      {"agvd_vda5050_states_total", {"State messages received from VDA 5050 vehicles.", c.states}},
      {"agvd_vda5050_visualizations_total", {"Visualization messages received.", c.visualizations}},
      {"agvd_vda5050_invalid_messages_total", {"Messages from VDA 5050 vehicles refused (not JSON, not the schema).", c.invalid_messages}},
      {"agvd_vda5050_orders_sent_total", {"Orders sent.", c.orders_sent}},
      {"agvd_vda5050_order_updates_sent_total", {"Order updates sent (the base extended).", c.order_updates_sent}},
      {"agvd_vda5050_instant_actions_sent_total", {"Instant actions sent (pause, resume, cancel).", c.instant_actions_sent}},
      {"agvd_vda5050_rejections_total", {"Goals a vehicle refused or failed, with its error.", c.rejections}},
      {"agvd_vda5050_obstacles_learned_total", {"Nodes a vehicle could not reach, blocked in the master's map (the way planned again).",
                                                c.obstacles_learned}}};
  for (const auto& [name, help] : counters) {
    out << "# HELP " << name << ' ' << help.first << "\n# TYPE " << name << " counter\n" << name << ' ' << help.second << '\n';
  }
  out << "# HELP agvd_vda5050_broker_connected 1 while the master is connected to its broker.\n"
         "# TYPE agvd_vda5050_broker_connected gauge\nagvd_vda5050_broker_connected "
      << (connected ? 1 : 0) << '\n';
  return out.str();
}

int run(const Args& args) {
  Logger log(args.log_format == "json");
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  std::signal(SIGPIPE, SIG_IGN);

  // The site: simulated (world and emulators in this process, reached through SimControl) or
  // real devices (the site file's device URIs).
  const std::string site_file = args.sim ? args.site : args.config;
  server::SiteDescription site;
  std::unique_ptr<server::SimControl> sim;
  std::unique_ptr<ChildProcess> broker_process;
  std::vector<std::unique_ptr<ChildProcess>> vehicle_processes;
  std::string broker = args.broker.empty() ? "tcp://127.0.0.1:1883" : args.broker;
  if (args.sim && args.vda5050) {
    // Each vehicle an agv-vehicle process with its own simulated world and devices, and agvd
    // their master control over a broker (started here unless one was given).
    const sim::Scenario scenario = server::loadScenario(site_file, args.seed);
    site = sim::siteDescription(scenario, fs::path(site_file).stem().string());
    if (args.broker.empty()) {
      broker_process = startMosquitto(fs::path(args.data_dir) / "mosquitto", broker);
      log.log("info", "mosquitto for the VDA 5050 vehicles on " + broker);
    }
    const fs::path agv_vehicle = fs::path(selfPath()).parent_path() / "agv-vehicle";
    for (auto& v : site.vehicles) {
      v.vda5050 = server::Vda5050Link{"agvd", v.name};
      vehicle_processes.push_back(std::make_unique<ChildProcess>(
          agv_vehicle.string(), std::vector<std::string>{"--sim", "--site", site_file, "--vehicle", v.name, "--seed", std::to_string(args.seed),
                                                         "--broker", broker, "--manufacturer", "agvd", "--serial", v.name}));
    }
    log.log("info", "simulated site " + site_file + ": " + std::to_string(site.vehicles.size()) + " agv-vehicle processes (VDA 5050 over " +
                        broker + ")");
  } else if (args.sim) {
    const sim::Scenario scenario = server::loadScenario(site_file, args.seed);
    sim::SimulatedSite simulated = sim::startSimulatedSite(scenario, fs::path(site_file).stem().string(), args.seed);
    sim = std::move(simulated.control);
    site = std::move(simulated.site);
    log.log("info", "simulated site " + site_file + ": " + std::to_string(site.vehicles.size()) +
                        " vehicles, their LMS151, NAV200 and motor board emulators on loopback");
  } else {
    site = server::loadSiteFile(site_file);
  }
  if (site.vehicles.empty()) throw server::SiteError(site_file + ": no vehicles");

  fs::create_directories(args.data_dir);
  {
    // The database and admin.key must never be reachable as static files.
    std::error_code ec;
    const fs::path data = fs::canonical(args.data_dir, ec);
    const fs::path web = fs::canonical(args.web_root, ec);
    if (!ec && server::pathInside(data, web)) {
      throw std::invalid_argument("--data-dir " + args.data_dir + " lies inside the web root " + args.web_root +
                                  ": its database and keys would be served; choose a directory outside it");
    }
  }
  db::Database database(fs::path(args.data_dir) / "agvd.db");
  db::MissionStore missions(database);
  db::MapStore maps(database);
  db::StationStore stations(database);
  db::KeyStore keys(database);
  ensureAdminKey(keys, args.data_dir, log);
  const std::int64_t map_id = storeSite(maps, site);

  std::vector<std::unique_ptr<server::VehicleRuntime>> vehicles;
  std::vector<server::FleetVehicle*> raw;
  std::unique_ptr<server::SiteMap> site_map;
  std::unique_ptr<vda5050::MasterControl> master;
  std::optional<planner::InflationOptions> inflation;  // the vehicles' (the site map's, an activated map's)
  for (std::size_t i = 0; i < site.vehicles.size(); ++i) {
    server::AgentConfig c = server::agentConfig(site, i, planner::Algorithm::DStarLite);
    if (!site_map) {
      // The site's one map, inflated as the vehicles inflate theirs.
      planner::CostOptions cost;
      cost.cost_weight = c.cost_weight;
      inflation = c.mapper.inflation;
      site_map = std::make_unique<server::SiteMap>(planner::Inflator(c.mapper.inflation, c.map.resolution()).inflate(c.map), cost);
    }
    const server::SiteVehicle& sv = site.vehicles[i];
    if (sv.vda5050) {
      if (!master) {
        vda5050::MqttOptions mo;
        mo.broker = vda5050::parseBrokerUrl(broker);
        mo.client_id = "agvd-master-" + std::to_string(::getpid());
        vda5050::MasterOptions o;
        o.map_id = site.name;
        o.grid = planner::Inflator(c.mapper.inflation, c.map.resolution()).inflate(c.map);
        o.offline_after_s = args.vda5050_timeout_s;
        master = std::make_unique<vda5050::MasterControl>(mo, std::move(o));
      }
      vda5050::Identity id;
      id.manufacturer = sv.vda5050->manufacturer;
      id.serial_number = sv.vda5050->serial_number;
      raw.push_back(&master->add(sv.name, id, sv.body.length_m, sv.body.width_m));
      continue;
    }
    c.log = [&log, name = sv.name](const std::string& line) { log.log("warning", name + ": " + line); };
    vehicles.push_back(std::make_unique<server::VehicleRuntime>(sv.name, c));
    raw.push_back(vehicles.back().get());
    if (sim) vehicles.back()->setSimProbe([control = sim.get(), i] { return control->truth(i); });
  }
  for (auto& v : vehicles) v->start();
  if (master) {
    master->start();
    log.log("info", "VDA 5050 master control on " + broker + " for " + std::to_string(raw.size() - vehicles.size()) + " vehicles");
  }
  server::FleetTrafficConfig fleet_config = server::trafficConfigFor(site, args.traffic);
  fleet_config.reassign_offline_after_s = args.reassign_offline_s;
  fleet_config.assign_by_cost = args.assign_by_cost;
  server::FleetManager fleet(missions, *site_map, raw, nowMs, fleet_config);
  fleet.onError([&log](const std::string& line) { log.log("error", line); });
  fleet.onEvent([&log](const db::MissionEvent& e, const db::Mission& m) {
    log.log("info", "mission " + std::to_string(m.id) + " " + e.state + ": " + e.reason);
  });

  server::StreamHub hub(fleet, missions, map_id);
  fleet.onEvent([&hub](const db::MissionEvent& e, const db::Mission& m) { hub.missionEvent(e, m); });
  // The map the vehicles drive: the site file's, or one activated since (POST
  // /api/v1/maps/{id}/activate; the choice kept in the settings, and taken again on start).
  std::atomic<std::int64_t> active_map{map_id};
  std::mutex activation;
  const auto activate = [&](const db::MapRecord& m, bool force) {
    std::lock_guard lock(activation);
    server::MapActivation r;
    if (master) {
      r.refused = "the site's VDA 5050 vehicles keep maps of their own (VDA 5050 2.0 sends none)";
      return r;
    }
    // Queued missions too: one being assigned is still queued until its vehicle drives it, and
    // one assigned after the switch would have been accepted against the other map.
    std::string busy;
    for (const auto& what : fleet.unfinished()) busy += (busy.empty() ? "" : "; ") + what;
    if (!busy.empty()) {
      r.refused = "missions not finished: " + busy + " (cancel or finish them first)";
      return r;
    }
    planner::OccupancyGrid known(static_cast<int>(m.width), static_cast<int>(m.height), m.resolution, {m.origin_x, m.origin_y});
    known.costs() = m.grid;
    planner::OccupancyGrid inflated = planner::Inflator(*inflation, known.resolution()).inflate(known);
    const server::SiteMap probe(inflated);
    char at[64];
    for (const auto& st : stations.list()) {
      if (const auto why = probe.blocked({st.x, st.y, st.theta})) {
        std::snprintf(at, sizeof at, " at (%.2f, %.2f)", st.x, st.y);
        r.blocked.emplace_back("station '" + st.name + "'" + at, *why);
      }
    }
    for (auto* v : fleet.vehicles()) {
      const auto p = v->snapshot().pose;
      if (const auto why = probe.blocked(p)) {
        std::snprintf(at, sizeof at, " at (%.2f, %.2f)", p.x, p.y);
        r.blocked.emplace_back("vehicle " + v->id() + at, *why);
      }
    }
    if (!r.blocked.empty() && !force) return r;
    for (auto* v : fleet.vehicles()) {
      if (const auto why = v->setMap(known)) log.log("error", "map " + std::to_string(m.id) + ": " + v->id() + " did not take it: " + *why);
    }
    site_map->reset(std::move(inflated));
    if (sim) sim->setMap(known);
    hub.mapChanged(m.id);
    database.setSetting("activeMap", std::to_string(m.id), nowMs());
    active_map = m.id;
    log.log("info", "map " + std::to_string(m.id) + " ('" + m.name + "' version " + std::to_string(m.version) + ") activated" +
                        (r.blocked.empty() ? "" : ", forced past " + std::to_string(r.blocked.size()) + " blocked places"));
    return r;
  };
  if (const auto chosen = database.setting("activeMap")) {
    // Activated before the last stop: the vehicles drive it again (forced: their places were
    // judged when it was activated, and they are where the site file puts them now).
    std::optional<std::int64_t> id;
    try {
      id = std::stoll(*chosen);
    } catch (const std::exception&) {
    }
    const auto m = id ? maps.get(*id, true) : std::nullopt;
    if (!m) {
      log.log("error", "the active map '" + *chosen + "' is not in the database: the site file's map is driven");
    } else if (*id != map_id) {
      const auto r = activate(*m, true);
      if (r.refused) log.log("error", "the active map " + *chosen + " could not be taken again: " + *r.refused);
    }
  }

  hub.start();
  fleet.start();
  // On the way out, also when a later step throws (the port taken), the fleet stops before the
  // hub it tells of its missions goes.
  struct FleetStop {
    server::FleetManager& fleet;
    ~FleetStop() { fleet.stop(); }
  } fleet_stop{fleet};

  server::ApiContext ctx;
  ctx.active_map_id = [&active_map] { return active_map.load(); };
  ctx.activate_map = activate;
  ctx.stream = &hub;
  ctx.log = [&log](const std::string& level, const std::string& line) { log.log(level, line); };
  ctx.db = &database;
  ctx.missions = &missions;
  ctx.keys = &keys;
  ctx.maps = &maps;
  ctx.stations = &stations;
  ctx.fleet = &fleet;
  ctx.map_id = map_id;
  ctx.simulation = args.sim;
  ctx.sim = sim.get();
  if (master) ctx.extra_metrics = [&master] { return vda5050Metrics(master->counters(), master->connected()); };
  server::Api api(ctx);
  server::HttpServerOptions ho;
  ho.bind_address = args.bind;
  ho.port = args.port;
  ho.web_root = args.web_root;
  ho.threads = args.http_threads;
  ho.workers = args.api_workers;
  ho.max_connections = static_cast<std::size_t>(args.max_connections);
  ho.header_timeout = millis(args.header_timeout_s);
  ho.idle_timeout = millis(args.idle_timeout_s);
  ho.write_timeout = millis(args.write_timeout_s);
  ho.tls_cert = args.tls_cert;
  ho.tls_key = args.tls_key;
  ho.log = [&log](const std::string& level, const std::string& message) { log.log(level, message); };
  // Each connection is a descriptor; the devices, the database and the emulators need some too.
  const auto limit = server::raiseOpenFileLimit(ho.max_connections + 256);
  if (limit) log.log("warning", *limit);
  server::HttpServer http(
      ho, [&api](const server::HttpRequest& r) { return api.handle(r); },
      [](const server::HttpRequest& r) { return server::Api::touchesDatabase(r); });
  server::HttpServer::StreamEndpoint endpoint;
  endpoint.open = [&api](const server::HttpRequest& r, server::HttpResponse& refusal) { return api.openStream(r, refusal); };
  endpoint.message = [&hub](server::StreamSubscriber& s, const std::string& text) { return hub.onClientMessage(s, text); };
  endpoint.close = [&hub](const std::shared_ptr<server::StreamSubscriber>& s) { hub.unsubscribe(s); };
  http.setStream(endpoint);
  const int port = http.start();
  std::cout << "agvd: serving " << (http.tls() ? "https" : "http") << "://" << (args.bind == "0.0.0.0" ? std::string("localhost") : args.bind) << ":" << port
            << "/ (UI and API, data in " << args.data_dir << ")" << std::endl;
  log.log("info", "listening on " + args.bind + ":" + std::to_string(port));
  if (log.json()) {
    const std::string url = std::string(http.tls() ? "https" : "http") + "://" + (args.bind == "0.0.0.0" ? std::string("127.0.0.1") : args.bind) +
                            ":" + std::to_string(port) + "/";
    log.log("info", "ready", {{"event", "ready"}, {"url", url}, {"port", port}, {"tls", http.tls()}});
  }

  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  log.log("info", "stopping: no new connections; WebSockets closed (1001); requests in flight get 5 s");
  http.stop(std::chrono::milliseconds(5000));
  hub.stop();
  fleet.stop();
  for (auto& v : vehicles) v->stop();
  if (master) master->stop();
  vehicle_processes.clear();  // SIGTERM: each publishes OFFLINE and stops
  broker_process.reset();
  if (sim) sim->stop();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
      std::cout << kUsage;
      return 0;
    }
  }
  try {
    return run(parse(argc, argv));
  } catch (const std::invalid_argument& e) {
    std::cerr << "agvd: error: " << e.what() << " (run 'agvd --help')\n";
  } catch (const std::exception& e) {
    std::cerr << "agvd: error: " << e.what() << '\n';
  }
  return 2;
}
