// agv-sim: runs scenarios of the simulated world with the real navigation loop (each vehicle's
// drivers talk to the emulators over loopback TCP; see server::runScenario) and writes what was
// measured against ground truth; or serves a site's emulators on fixed ports for agvd to use.

#include <CLI/CLI.hpp>

#include "agv/cli/usage.hpp"
#include <algorithm>
#include <csignal>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "agv/planner/scenario_runner.hpp"
#include "agv/fleetsim/fleet_run.hpp"
#include "agv/sim/fault_trial.hpp"
#include "agv/sim/scenario_file.hpp"
#include "agv/sim/runner.hpp"
#include "agv/sim/site.hpp"

namespace {

using json = nlohmann::ordered_json;
using namespace agv;
namespace fs = std::filesystem;

// The text of --help: the synopsis, then one paragraph per subcommand (each also the footer of
// that subcommand's --help).
constexpr const char* kSynopsis = R"(agv-sim: scenarios of the simulated world, driven by the real navigation loop

Usage:
  agv-sim run --scenario FILE.json --out DIR [--seed N] [--realtime] [--algo dstarlite|dstar]
  agv-sim serve --site FILE.json [--bind ADDR] [--base-port N] [--seed N]
  agv-sim faults [--realtime] [--only NAME]
  agv-sim fleet --site FILE.json --missions M --rate R --seed S --out DIR [--vehicles N] [--traffic on|off] [--assign length|cost] [--pass on|off] [--threads N]

)";

constexpr const char* kRunText = R"(run: drives every vehicle of the scenario from its start to its goal. The scenario names a map (a
Moving AI .map relative to the scenario, "generate" with kind, width, height, seed, or "random"
for a whole seeded random scenario), the hidden boxes and moving obstacles that are not on the map,
reflectors (default: every 4 m along the walls), the vehicles' starts and goals ([x, y, theta] in
metres and radians) and noise levels; see docker/scenarios/ and docs/simulation.md. By default the
world runs on a fixed-step lockstep clock, as fast as the machine allows and the same for the same
seed; --realtime runs it on the wall clock (as agvd does). Writes DIR/summary.json (reachedGoal,
collisions, replans, maxTrackingErrorM, rmsTrackingErrorM (from the world's truth), truth
{maxCrossTrackM, rmsCrossTrackM, maxLocalizationErrorM, rmsLocalizationErrorM, goalErrorM,
goalHeadingErrorRad}, pathLengthM, durationS, replanUs,
scanToCommandUs, and per vehicle under "vehicles"), DIR/map.svg and DIR/tracking.svg. The last
line on stdout is the summary. Exit status: 0 every goal reached without collision, 1 not, 2 bad
usage or scenario.)";

constexpr const char* kServeText = R"(serve: runs the site's world in real time with the emulators of every vehicle (LMS151, NAV200,
motor board) listening on ADDR (default 0.0.0.0): vehicle i on ports base+3i (LMS151), base+3i+1
(NAV200, serial over TCP) and base+3i+2 (motor board, Modbus TCP); base defaults to 2111. Prints
one JSON line per vehicle with its endpoints, then "ready", and runs until SIGINT or SIGTERM.)";

constexpr const char* kFaultsText = R"(faults: the fault policy's figures (docs/devices.md). For every device and fault (stall and
disconnect for 2 s, garbage and corrupt telegrams for 1 s), a vehicle drives a corridor at 1 m/s;
as it passes x = 6 m the fault begins and a box 2.4 m wide is dropped 1.2 m ahead of its bumper.
Prints one JSON line per fault, measured in the world's truth: stopCommandedMs, standstillMs,
drivenM and brakingM after the fault, contacts, reachedGoal, durationS, the alarms in order; then
ten 0.1 s NAV200 blips against a run without. --only runs the faults whose name contains NAME.
Exit status 0 when no fault ends in a contact or a missed goal.)";

constexpr const char* kFleetText = R"(fleet: a deterministic fleet simulation on the lockstep clock. A WMS sends M missions, each to a
station of the site drawn from the seed, R per simulated minute; agvd's fleet manager with its
traffic control (claims, waits, yields, deadlock resolution, parking) dispatches them and every
vehicle's real loop drives through its drivers and the emulators. Runs until every mission has
ended (or --time-limit simulated seconds, default the sending time plus 600 s). --vehicles N takes
the first N of the site's vehicles; --traffic off leaves the vehicles to see each other by laser
only. A site with "fleetMissions" ([{atS, station, vehicle, priority}]) and "fleetFaults" ([{atS,
vehicle, device, fault, seconds}]) is a scripted scenario: those missions are sent instead. Writes DIR/summary.json (missions {sent, completed, failed, cancelled, unfinished},
failureReasons, missionsPerHour, missionS {median, p95, max}, waits {count, maxS}, deadlocks
{detected, resolved}, yields, parkings, handovers, collisions {static, vehicle, moving} from the world's truth,
maxTrackingErrorM (truth) and maxTrackingErrorAt {vehicle, t, x, y}, oneWayAgainstM (truth: metres driven against a one-way aisle),
scanToCommandP99Ms, assignMs {median, p99, max} (wall ms to choose a vehicle for a mission),
assignCpuMs {median, p99, max} (the fleet worker's CPU ms for it),
simulatedS, wallS) and DIR/trails.svg (every
vehicle's true trail over the map, waits marked). The last line on stdout is the summary. Exit
status: 0 every mission completed without collision, 1 not, 2 bad usage or site.)";

std::string usage() {
  return std::string(kSynopsis) + kRunText + "\n\n" + kServeText + "\n\n" + kFaultsText + "\n\n" + kFleetText + "\n";
}

json percentileJson(const std::vector<double>& v) {
  const auto p = planner::percentiles(v);
  return {{"median", p.median}, {"p99", p.p99}};
}

std::string svgHeader(double w, double h, double scale) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" viewBox=\"0 0 %.3f %.3f\">\n", w * scale,
                h * scale, w, h);
  return buf;
}

json truthJson(const server::TruthFigures& f) {
  return {{"maxCrossTrackM", f.max_cross_track_m},
          {"rmsCrossTrackM", f.rms_cross_track_m},
          {"maxLocalizationErrorM", f.max_localization_error_m},
          {"rmsLocalizationErrorM", f.rms_localization_error_m},
          {"goalErrorM", f.goal_error_m},
          {"goalHeadingErrorRad", f.goal_heading_error_rad}};
}

json vehicleJson(const server::VehicleRunResult& r) {
  json contacts = json::array();
  for (const auto& c : r.contacts) {
    contacts.push_back({{"t", c.t_s}, {"x", c.pose.x}, {"y", c.pose.y}, {"theta", c.pose.theta}, {"with", c.with}, {"collision", c.counted}});
  }
  return {{"name", r.name},
          {"contacts", contacts},
          {"reachedGoal", r.reached_goal},
          {"failureReason", r.reached_goal ? json(nullptr) : json(r.failure_reason)},
          {"collisions", r.collisions},
          {"movingObstacleCollisions", r.moving_obstacle_collisions},
          {"struckWhileStopped", r.struck_while_stopped},
          {"stoppedAtEnd", r.stopped_at_end},
          {"replans", r.replans},
          {"plansFromScratch", r.plans_from_scratch},
          {"emergencyStops", r.emergency_stops},
          {"maxTrackingErrorM", r.max_tracking_error_m},
          {"rmsTrackingErrorM", r.rms_tracking_error_m},
          {"truth", truthJson(r.truth_figures)},
          {"estimated", {{"maxTrackingErrorM", r.estimated_max_tracking_error_m}, {"rmsTrackingErrorM", r.estimated_rms_tracking_error_m}}},
          {"metHiddenObstacle", r.met_hidden_obstacle},
          {"replansAfterMeeting", r.replans_after_meeting},
          {"pathLengthM", r.path_length_m},
          {"durationS", r.duration_s},
          {"replanUs", percentileJson(r.replan_us)},
          {"scanToCommandUs", percentileJson(r.scan_to_command_us)}};
}

/// The map's obstacles as cells: known ones hatched grey (pattern "h"), and sensed ones hatched red
/// (pattern "s") where `sensed` says so. Grid rows run from the top (the highest y) down, as in SVG.
void writeObstacleCells(std::ostream& f, const planner::OccupancyGrid& known, const std::function<bool(planner::Cell)>& sensed) {
  const double resolution = known.resolution();
  for (int y = 0; y < known.height(); ++y) {
    for (int x = 0; x < known.width(); ++x) {
      const bool fixed = known.cost({x, y}) == planner::kLethalCost;
      if (!fixed && !(sensed && sensed({x, y}))) continue;
      f << "<rect x=\"" << x * resolution << "\" y=\"" << y * resolution << "\" width=\"" << resolution
        << "\" height=\"" << resolution << "\" fill=\"url(#" << (fixed ? "h" : "s") << ")\"/>\n";
    }
  }
}

constexpr const char* kHatches =
    "<defs><pattern id=\"h\" width=\"0.1\" height=\"0.1\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(45)\">"
    "<rect width=\"0.1\" height=\"0.1\" fill=\"#999\"/><rect width=\"0.04\" height=\"0.1\" fill=\"#222\"/></pattern>"
    "<pattern id=\"s\" width=\"0.1\" height=\"0.1\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(-45)\">"
    "<rect width=\"0.1\" height=\"0.1\" fill=\"#e99\"/><rect width=\"0.04\" height=\"0.1\" fill=\"#a00\"/></pattern></defs>\n";

void writeMapSvg(const fs::path& file, const sim::Scenario& sc, const server::SimRunResult& run) {
  // Grid rows run from the top (the highest y) down, as in the SVG. The map: known obstacles hatched, sensed ones hatched red, hidden boxes dashed, planned paths
  // dotted, executed paths solid (the paper's Fig. 7/8).
  const auto& known = sc.known;
  const double resolution = known.resolution();
  const double W = known.width() * resolution, H = known.height() * resolution;
  const double scale = 40.0;
  std::ofstream f(file);
  f << svgHeader(W, H, scale) << kHatches << "<rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n";
  writeObstacleCells(f, known, [&](planner::Cell c) {
    for (const auto& v : run.vehicles) {
      if (v.sensed.size() == known.size() && v.sensed.cost(c) == planner::kLethalCost) return true;
    }
    return false;
  });
  for (const auto& b : sc.boxes) {
    f << "<rect x=\"" << b.min.x << "\" y=\"" << H - b.max.y << "\" width=\"" << b.max.x - b.min.x << "\" height=\""
      << b.max.y - b.min.y << "\" fill=\"none\" stroke=\"#a00\" stroke-width=\"0.03\" stroke-dasharray=\"0.1 0.05\"/>\n";
  }
  for (const auto& m : sc.moving) {
    f << "<polyline fill=\"none\" stroke=\"#ef6c00\" stroke-width=\"0.02\" stroke-dasharray=\"0.05 0.05\" points=\"";
    for (const auto& p : m.waypoints) f << p.x << ',' << H - p.y << ' ';
    f << "\"/>\n";
  }
  auto polyline = [&](const std::vector<planner::Point2>& pts, const char* style) {
    f << "<polyline fill=\"none\" " << style << " points=\"";
    for (const auto& p : pts) f << p.x << ',' << H - p.y << ' ';
    f << "\"/>\n";
  };
  for (std::size_t i = 0; i < run.vehicles.size(); ++i) {
    polyline(run.vehicles[i].planned, "stroke=\"#1565c0\" stroke-width=\"0.06\" stroke-linecap=\"round\" stroke-dasharray=\"0.01 0.15\"");
    polyline(run.vehicles[i].trail, "stroke=\"#2e7d32\" stroke-width=\"0.03\"");
    const auto& v = sc.vehicles[i];
    f << "<circle cx=\"" << v.start.x << "\" cy=\"" << H - v.start.y << "\" r=\"0.15\" fill=\"#2e7d32\"/>\n";
    if (v.goal) f << "<circle cx=\"" << v.goal->x << "\" cy=\"" << H - v.goal->y << "\" r=\"0.15\" fill=\"#1565c0\"/>\n";
  }
  f << "</svg>\n";
}

void writeTrackingSvg(const fs::path& file, const server::SimRunResult& run) {
  // Tracking error over time (cm) with the +-5 cm band of the paper, one line per vehicle.
  double tw = 1.0;
  for (const auto& v : run.vehicles) tw = std::max(tw, v.duration_s);
  const double th = 10.0;  // 0..10 cm
  std::ofstream f(file);
  f << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"800\" height=\"300\" viewBox=\"-2 -1 " << tw + 4 << ' ' << th + 2
    << "\" preserveAspectRatio=\"none\">\n<rect x=\"0\" y=\"0\" width=\"" << tw << "\" height=\"" << th
    << "\" fill=\"#fafafa\" stroke=\"#888\" stroke-width=\"0.02\"/>\n<line x1=\"0\" y1=\"" << th - 5 << "\" x2=\"" << tw
    << "\" y2=\"" << th - 5 << "\" stroke=\"#c62828\" stroke-width=\"0.05\" stroke-dasharray=\"0.3 0.2\"/>\n";
  const char* colours[] = {"#1565c0", "#2e7d32", "#6a1b9a", "#ef6c00"};
  for (std::size_t i = 0; i < run.vehicles.size(); ++i) {
    f << "<polyline fill=\"none\" stroke=\"" << colours[i % 4] << "\" stroke-width=\"0.05\" points=\"";
    for (const auto& [t, e] : run.vehicles[i].tracking) f << t << ',' << th - std::min(th, e * 100.0) << ' ';
    f << "\"/>\n";
  }
  f << "</svg>\n";
}

/// The arguments as given (numbers as text, checked where they are used, with agv-sim's messages).
struct RunArgs {
  std::string scenario, out, seed, algo = "dstarlite";
  bool realtime = false;
};

struct ServeArgs {
  std::string site, bind = "0.0.0.0", base_port, seed;
};

struct FaultsArgs {
  std::string only;
  bool realtime = false;
};

struct FleetArgs {
  std::string site, out, missions, rate, seed, vehicles, traffic = "on", time_limit, threads, assign = "cost", pass = "off";
};

/// A whole number up to max, or the fallback when the option is not given (or given empty).
std::uint32_t unsignedArg(const std::string& key, const std::string& v, std::uint32_t fallback, std::uint32_t max) {
  if (v.empty()) return fallback;
  std::size_t used = 0;
  unsigned long n = 0;
  try {
    n = std::stoul(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || n > max) throw std::invalid_argument(key + " must be a whole number up to " + std::to_string(max) + ", got '" + v + "'");
  return static_cast<std::uint32_t>(n);
}

int run(const RunArgs& args) {
  const std::string& scenario_file = args.scenario;
  const std::string& out_dir = args.out;
  const std::string& algo = args.algo;
  const std::uint32_t seed = unsignedArg("--seed", args.seed, 1, 0xFFFFFFFFu);
  const bool realtime = args.realtime;
  if (scenario_file.empty() || out_dir.empty()) throw std::invalid_argument("run needs --scenario FILE and --out DIR");
  planner::Algorithm algorithm{};
  if (!planner::parseAlgorithm(algo, algorithm) || algorithm == planner::Algorithm::AStar) {
    throw std::invalid_argument("--algo must be dstarlite or dstar");
  }
  sim::Scenario sc = server::loadScenario(scenario_file, seed);
  for (std::size_t i = 0; i < sc.vehicles.size(); ++i) {
    if (!sc.vehicles[i].goal) throw sim::ScenarioError(scenario_file + ": vehicle '" + sc.vehicles[i].name + "' has no goal");
  }

  server::SimRunOptions o;
  o.realtime = realtime;
  o.algorithm = algorithm;
  o.seed = seed;
  o.progress = [](double t, const std::string& status) { std::fprintf(stderr, "agv-sim: t=%.0f s %s\n", t, status.c_str()); };
  o.log = [&sc](std::size_t vehicle, double t, const std::string& line) {
    std::fprintf(stderr, "agv-sim: t=%.2f s %s: %s\n", t, sc.vehicles.at(vehicle).name.c_str(), line.c_str());
  };
  const server::SimRunResult result = server::runScenario(sc, o);

  bool reached = true, stopped = true;
  std::size_t collisions = 0, struck = 0;
  std::uint64_t replans = 0, scratch = 0, estops = 0;
  double max_err = 0, rms = 0, length = 0, duration = 0;
  server::TruthFigures truth;  // the worst of the vehicles
  std::vector<double> replan_us, s2c_us;
  std::string reason;
  json vehicles = json::array();
  for (const auto& v : result.vehicles) {
    reached = reached && v.reached_goal;
    stopped = stopped && v.stopped_at_end;
    if (!v.reached_goal && reason.empty()) reason = v.name + ": " + v.failure_reason;
    collisions += v.collisions;
    struck += v.struck_while_stopped;
    replans += v.replans;
    scratch += v.plans_from_scratch;
    estops += v.emergency_stops;
    max_err = std::max(max_err, v.max_tracking_error_m);
    rms = std::max(rms, v.rms_tracking_error_m);
    const server::TruthFigures& f = v.truth_figures;
    truth.max_cross_track_m = std::max(truth.max_cross_track_m, f.max_cross_track_m);
    truth.rms_cross_track_m = std::max(truth.rms_cross_track_m, f.rms_cross_track_m);
    truth.max_localization_error_m = std::max(truth.max_localization_error_m, f.max_localization_error_m);
    truth.rms_localization_error_m = std::max(truth.rms_localization_error_m, f.rms_localization_error_m);
    truth.goal_error_m = std::max(truth.goal_error_m, f.goal_error_m);
    truth.goal_heading_error_rad = std::max(truth.goal_heading_error_rad, f.goal_heading_error_rad);
    length += v.path_length_m;
    duration = std::max(duration, v.duration_s);
    replan_us.insert(replan_us.end(), v.replan_us.begin(), v.replan_us.end());
    s2c_us.insert(s2c_us.end(), v.scan_to_command_us.begin(), v.scan_to_command_us.end());
    vehicles.push_back(vehicleJson(v));
  }
  json summary = {{"scenario", scenario_file},
                  {"algo", algo},
                  {"seed", seed},
                  {"reachedGoal", reached},
                  {"failureReason", reached ? json(nullptr) : json(reason)},
                  {"collisions", collisions},
                  {"struckWhileStopped", struck},
                  {"stoppedAtEnd", stopped},
                  {"replans", replans},
                  {"plansFromScratch", scratch},
                  {"emergencyStops", estops},
                  {"maxTrackingErrorM", max_err},
                  {"rmsTrackingErrorM", rms},
                  {"truth", truthJson(truth)},
                  {"pathLengthM", length},
                  {"durationS", duration},
                  {"replanUs", percentileJson(replan_us)},
                  {"scanToCommandUs", percentileJson(s2c_us)},
                  {"realtime", realtime},
                  {"wallTimeS", result.wall_time_s},
                  {"vehicles", vehicles}};
  if (sc.expect_reachable) summary["expectReachable"] = *sc.expect_reachable;

  fs::create_directories(out_dir);
  {
    std::ofstream f(fs::path(out_dir) / "summary.json");
    f << summary.dump(2) << '\n';
  }
  writeMapSvg(fs::path(out_dir) / "map.svg", sc, result);
  writeTrackingSvg(fs::path(out_dir) / "tracking.svg", result);
  std::cout << summary.dump() << std::endl;
  return reached && collisions == 0 ? 0 : 1;
}

volatile std::sig_atomic_t g_stop = 0;
extern "C" void onSignal(int) { g_stop = 1; }

int serve(const ServeArgs& args) {
  const std::string& site_file = args.site;
  if (site_file.empty()) throw std::invalid_argument("serve needs --site FILE");
  const std::uint32_t seed = unsignedArg("--seed", args.seed, 1, 0xFFFFFFFFu);
  const std::uint32_t base = unsignedArg("--base-port", args.base_port, 2111, 65000);
  const sim::Scenario sc = server::loadScenario(site_file, seed);
  if (base + 3 * sc.vehicles.size() > 65535) throw std::invalid_argument("--base-port too high for " + std::to_string(sc.vehicles.size()) + " vehicles");
  sim::SiteOptions so;
  so.bind_address = args.bind;
  so.base_port = static_cast<int>(base);
  so.nav200.position_noise_m = sc.noise.nav200_position_m;
  so.nav200.heading_noise_rad = sc.noise.nav200_heading_rad;
  so.nav200.dropout_probability = sc.noise.nav200_dropout;
  so.nav200.seed = seed;
  sim::Site site(sim::buildWorld(sc), so);
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  const auto& endpoints = site.start();
  for (std::size_t i = 0; i < endpoints.size(); ++i) {
    std::cout << json{{"vehicle", sc.vehicles[i].name},
                      {"lms151", endpoints[i].lms151},
                      {"nav200", endpoints[i].nav200},
                      {"motor", endpoints[i].motor}}
                     .dump()
              << '\n';
  }
  std::cout << "ready" << std::endl;
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::cerr << "agv-sim: stopping\n";
  site.stop();
  return 0;
}

int faults(const FaultsArgs& args) {
  const bool realtime = args.realtime;
  const std::string& only = args.only;
  bool all_good = true;
  const auto line = [&](const std::string& name, const server::FaultTrial& r) {
    const json j = {{"fault", name},
                    {"realtime", realtime},
                    {"stopCommandedMs", std::lround(r.stop_commanded_s * 1000.0)},
                    {"standstillMs", std::lround(r.standstill_s * 1000.0)},
                    {"drivenM", std::round(r.driven_m * 1000.0) / 1000.0},
                    {"brakingM", std::round(r.braking_m * 1000.0) / 1000.0},
                    {"speedAtFaultMS", std::round(r.speed_at_fault_m_s * 1000.0) / 1000.0},
                    {"contacts", r.run.contacts.size()},
                    {"reachedGoal", r.run.reached_goal},
                    {"failureReason", r.run.failure_reason.empty() ? json(nullptr) : json(r.run.failure_reason)},
                    {"durationS", std::round(r.run.duration_s * 100.0) / 100.0},
                    {"alarms", r.alarm_order}};
    std::cout << j.dump() << std::endl;
    all_good = all_good && r.run.contacts.empty() && r.run.reached_goal;
  };
  for (const auto& f : server::standardFaults()) {
    if (!only.empty() && f.name.find(only) == std::string::npos) continue;
    server::FaultTrialOptions o;
    o.fault = f;
    o.realtime = realtime;
    o.log = [](std::size_t, double t, const std::string& text) { std::fprintf(stderr, "agv-sim: t=%.2f s %s\n", t, text.c_str()); };
    line(f.name, server::runFaultTrial(o));
  }
  if (only.empty() || std::string("nav200 blips").find(only) != std::string::npos) {
    server::FaultTrialOptions o;
    o.realtime = realtime;
    o.drop_box = false;
    line("none", server::runFaultTrial(o));
    for (int i = 0; i < 10; ++i) o.nav200_blips_s.push_back(2.0 + 1.5 * i);
    line("nav200 blips 10 x 0.1 s", server::runFaultTrial(o));
  }
  return all_good ? 0 : 1;
}



/// A percentile by nearest rank (q in 0..1) of `v`; 0 when empty.
double rankPercentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(k, 1, v.size()) - 1];
}

void writeTrailsSvg(const fs::path& file, const sim::Scenario& sc, const server::FleetRunResult& run) {
  const auto& known = sc.known;
  const double W = known.width() * known.resolution(), H = known.height() * known.resolution();
  std::ofstream f(file);
  f << svgHeader(W, H, 20.0) << kHatches << "<rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n";
  writeObstacleCells(f, known, {});
  for (const auto& st : sc.stations) {
    f << "<rect x=\"" << st.pose.x - 0.2 << "\" y=\"" << H - st.pose.y - 0.2
      << "\" width=\"0.4\" height=\"0.4\" fill=\"none\" stroke=\"#1565c0\" stroke-width=\"0.05\"><title>" << st.name
      << "</title></rect>\n";
  }
  for (const auto& p : sc.parking) {
    f << "<rect x=\"" << p.pose.x - 0.2 << "\" y=\"" << H - p.pose.y - 0.2
      << "\" width=\"0.4\" height=\"0.4\" fill=\"none\" stroke=\"#2e7d32\" stroke-width=\"0.05\" stroke-dasharray=\"0.1 0.05\"><title>"
      << p.name << "</title></rect>\n";
  }
  const char* colours[] = {"#1565c0", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f", "#ad1457", "#558b2f", "#4e342e"};
  for (std::size_t i = 0; i < run.vehicles.size(); ++i) {
    const auto& v = run.vehicles[i];
    f << "<polyline fill=\"none\" stroke=\"" << colours[i % 8] << "\" stroke-width=\"0.05\" stroke-opacity=\"0.7\" points=\"";
    for (const auto& p : v.trail) f << p.x << ',' << H - p.y << ' ';
    f << "\"><title>" << v.name << "</title></polyline>\n";
    for (const auto& w : v.waits) {
      f << "<circle cx=\"" << w.x << "\" cy=\"" << H - w.y << "\" r=\"0.18\" fill=\"none\" stroke=\"#c62828\" stroke-width=\"0.05\"><title>"
        << v.name << " waited here</title></circle>\n";
    }
  }
  f << "</svg>\n";
}

int fleetRun(const FleetArgs& args) {
  if (args.site.empty()) throw std::invalid_argument("fleet needs --site FILE.json");
  if (args.out.empty()) throw std::invalid_argument("fleet needs --out DIR");

  if (args.traffic != "on" && args.traffic != "off") throw std::invalid_argument("--traffic must be on or off, got '" + args.traffic + "'");
  server::FleetRunOptions o;
  o.missions = unsignedArg("--missions", args.missions, 30, 100000);
  o.seed = unsignedArg("--seed", args.seed, 1, 2147483647);
  o.vehicles = unsignedArg("--vehicles", args.vehicles, 0, 1000);
  o.threads = unsignedArg("--threads", args.threads, 0, 256);
  o.traffic = args.traffic == "on";
  if (args.assign != "length" && args.assign != "cost") throw std::invalid_argument("--assign must be length or cost, got '" + args.assign + "'");
  o.assign_by_cost = args.assign == "cost";
  if (args.pass != "on" && args.pass != "off") throw std::invalid_argument("--pass must be on or off, got '" + args.pass + "'");
  o.pass_by = args.pass == "on";
  // Checked by CLI11 (agv::cli::numberAbove) as the arguments were read.
  o.rate_per_min = args.rate.empty() ? 12.0 : std::stod(args.rate);
  if (!args.time_limit.empty()) o.time_limit_s = std::stod(args.time_limit);
  const sim::Scenario sc = server::loadScenario(args.site, o.seed);
  // A site with its own script (fleetMissions) needs no --missions, --rate or --seed.
  if (sc.fleet_missions.empty()) {
    if (args.missions.empty()) throw std::invalid_argument("fleet needs --missions M (or a site with fleetMissions)");
    if (args.rate.empty()) throw std::invalid_argument("fleet needs --rate R (missions per simulated minute)");
    if (args.seed.empty()) throw std::invalid_argument("fleet needs --seed S");
  }
  fs::create_directories(args.out);
  o.work_dir = args.out;
  o.progress = [](double t, const std::string& status) { std::cerr << "agv-sim fleet: t=" << static_cast<int>(t) << " s: " << status << '\n'; };
  const server::FleetRunResult r = server::runFleet(sc, o);
  if (!r.error.empty()) {
    std::cerr << "agv-sim: error: " << r.error << '\n';
    return 1;
  }
  json reasons = json::object();
  for (const auto& [why, count] : r.failure_reasons) reasons[why] = count;
  const double span_h = (r.last_ended_s - r.first_sent_s) / 3600.0;
  const json summary = {
      {"site", args.site},
      {"vehicles", r.vehicles.size()},
      {"seed", o.seed},
      {"traffic", o.traffic ? "on" : "off"},
      {"assign", args.assign},
      {"pass", args.pass},
      {"missions", {{"sent", r.sent}, {"completed", r.completed}, {"failed", r.failed}, {"cancelled", r.cancelled}, {"unfinished", r.unfinished}}},
      {"failureReasons", reasons},
      {"missionsPerHour", span_h > 0 ? static_cast<double>(r.completed) / span_h : 0.0},
      {"missionS", {{"median", rankPercentile(r.mission_s, 0.5)}, {"p95", rankPercentile(r.mission_s, 0.95)}, {"max", rankPercentile(r.mission_s, 1.0)}}},
      {"waits",
       {{"count", r.waits},
        {"maxS", r.max_wait_s},
        {"longest",
         {{"vehicle", r.longest_wait_vehicle},
          {"waitingFor", r.longest_wait_for},
          {"fromS", r.longest_wait_from_s},
          {"x", r.longest_wait_at.x},
          {"y", r.longest_wait_at.y}}}}},
      {"deadlocks", {{"detected", r.deadlocks_detected}, {"resolved", r.deadlocks_resolved}}},
      {"yields", r.yields},
      {"parkings", r.parkings},
      {"handovers", r.handovers},
      {"collisions", {{"static", r.collisions_static}, {"vehicle", r.collisions_vehicle}, {"moving", r.collisions_moving}}},
      {"maxTrackingErrorM", r.max_tracking_error_m},
      {"maxTrackingErrorAt", {{"vehicle", r.max_tracking_at.vehicle}, {"t", r.max_tracking_at.t_s}, {"x", r.max_tracking_at.at.x}, {"y", r.max_tracking_at.at.y}}},
      {"oneWayAgainstM", r.one_way_against_m},
      {"scanToCommandP99Ms", rankPercentile(r.scan_to_command_ms, 0.99)},
      {"assignMs", {{"median", r.assign_p50_ms}, {"p99", r.assign_p99_ms}, {"max", r.assign_max_ms}}},
      {"assignCpuMs", {{"median", r.assign_cpu_p50_ms}, {"p99", r.assign_cpu_p99_ms}, {"max", r.assign_cpu_max_ms}}},
      {"simulatedS", r.simulated_s},
      {"wallS", r.wall_s}};
  std::ofstream(fs::path(args.out) / "summary.json") << summary.dump(2) << '\n';
  writeTrailsSvg(fs::path(args.out) / "trails.svg", sc, r);
  std::cout << summary.dump() << '\n';
  const bool clean = r.collisions_static + r.collisions_vehicle + r.collisions_moving == 0;
  return r.completed == r.sent && r.unfinished == 0 && clean ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("agv-sim: scenarios of the simulated world, driven by the real navigation loop", "agv-sim");
  app.set_help_flag();  // agv-sim --help prints usage() (below)
  app.require_subcommand(1);
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeFirst);  // the first one counts
  const auto subcommand = [&app](const char* name, const char* description, const char* footer) {
    CLI::App* sub = app.add_subcommand(name, description);
    sub->set_help_flag("-h,--help", "this text");
    sub->footer(footer);
    return sub;
  };

  RunArgs run_args;
  CLI::App* run_cmd = subcommand("run", "drives every vehicle of a scenario from its start to its goal", kRunText);
  run_cmd->add_option("--scenario", run_args.scenario, "the scenario (JSON)")->type_name("FILE.json");
  run_cmd->add_option("--out", run_args.out, "directory for summary.json, map.svg and tracking.svg")->type_name("DIR");
  run_cmd->add_option("--seed", run_args.seed, "seed of the noise and of a random scenario (default 1)")->type_name("N");
  run_cmd->add_flag("--realtime", run_args.realtime, "run on the wall clock (default: lockstep, as fast as it goes)");
  run_cmd->add_option("--algo", run_args.algo, "the planner (default dstarlite)")->type_name("dstarlite|dstar");

  ServeArgs serve_args;
  CLI::App* serve_cmd = subcommand("serve", "serves a site's emulators on fixed ports until SIGINT or SIGTERM", kServeText);
  serve_cmd->add_option("--site", serve_args.site, "the site (a scenario file)")->type_name("FILE.json");
  serve_cmd->add_option("--bind", serve_args.bind, "address to listen on (default 0.0.0.0)")->type_name("ADDR");
  serve_cmd->add_option("--base-port", serve_args.base_port, "port of vehicle 0's LMS151 (default 2111)")->type_name("N");
  serve_cmd->add_option("--seed", serve_args.seed, "noise seed of the NAV200s (default 1)")->type_name("N");

  FaultsArgs faults_args;
  CLI::App* faults_cmd = subcommand("faults", "the fault policy's figures: one JSON line per fault", kFaultsText);
  faults_cmd->add_flag("--realtime", faults_args.realtime, "run on the wall clock (default: lockstep)");
  faults_cmd->add_option("--only", faults_args.only, "only the faults whose name contains NAME")->type_name("NAME");

  FleetArgs fleet_args;
  CLI::App* fleet_cmd = subcommand("fleet", "a deterministic fleet simulation: missions from a WMS, traffic control, summary.json", kFleetText);
  fleet_cmd->add_option("--site", fleet_args.site, "the site (a scenario file with stations)")->type_name("FILE.json");
  fleet_cmd->add_option("--missions", fleet_args.missions, "missions to send")->type_name("M");
  fleet_cmd->add_option("--rate", fleet_args.rate, "missions per simulated minute")->type_name("R")->check(agv::cli::numberAbove(0, 6000));
  fleet_cmd->add_option("--seed", fleet_args.seed, "seed of the stations drawn and the devices' noise")->type_name("S");
  fleet_cmd->add_option("--out", fleet_args.out, "directory for summary.json and trails.svg")->type_name("DIR");
  fleet_cmd->add_option("--vehicles", fleet_args.vehicles, "the first N of the site's vehicles (default all)")->type_name("N");
  fleet_cmd->add_option("--traffic", fleet_args.traffic, "traffic control (default on)")->type_name("on|off");
  fleet_cmd->add_option("--assign", fleet_args.assign,
                        "how assignment ranks idle vehicles: cost (default: the path's cost plus the expected waiting, from a search that "
                        "stops at the best) or length (the path's metres, from a field of the whole map per mission: 5-10x the work)")
      ->type_name("length|cost");
  fleet_cmd->add_option("--pass", fleet_args.pass,
                        "two meeting head-on where the aisle is wide enough: one stands aside, the other drives round it (default off: "
                        "see docs/simulation.md)")
      ->type_name("on|off");
  fleet_cmd->add_option("--threads", fleet_args.threads, "threads for the vehicles' loops (default one per core; the run is the same for any number)")
      ->type_name("N");
  fleet_cmd->add_option("--time-limit", fleet_args.time_limit, "simulated seconds before the run stops")
      ->type_name("S")
      ->check(agv::cli::numberAbove(0, 864000));

  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::cout << usage();
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  try {
    if (command != "run" && command != "serve" && command != "faults" && command != "fleet") {
      std::cerr << "agv-sim: error: unknown subcommand '" << command << "' (run 'agv-sim --help')\n";
      return 2;
    }
    try {
      app.parse(argc, argv);
    } catch (const CLI::CallForHelp&) {
      std::cout << app.help();  // the subcommand's
      return 0;
    } catch (const CLI::ParseError& e) {
      throw std::invalid_argument(agv::cli::usageMessage(app, e, {}, {.stray_is_option = true}));
    }
    if (run_cmd->parsed()) return run(run_args);
    if (serve_cmd->parsed()) return serve(serve_args);
    if (faults_cmd->parsed()) return faults(faults_args);
    if (fleet_cmd->parsed()) return fleetRun(fleet_args);
    std::cerr << "agv-sim: error: unknown subcommand '" << command << "' (run 'agv-sim --help')\n";
  } catch (const sim::ScenarioError& e) {
    std::cerr << "agv-sim: error: " << e.what() << '\n';
  } catch (const std::invalid_argument& e) {
    std::cerr << "agv-sim: error: " << e.what() << " (run 'agv-sim --help')\n";
  } catch (const std::exception& e) {
    std::cerr << "agv-sim: error: " << e.what() << '\n';
  }
  return 2;
}
