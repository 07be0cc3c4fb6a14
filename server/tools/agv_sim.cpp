// agv-sim: runs scenarios of the simulated world with the real navigation loop: one vehicle's
// drivers talk to the emulators over loopback TCP, the loop plans with D* Lite (or D*), and the
// run is measured against ground truth. Writes DIR/summary.json (its last line on stdout too),
// DIR/map.svg (map, sensed obstacles, planned and executed paths, hidden obstacles) and
// DIR/tracking.svg (tracking error over time, the paper's Fig. 9).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "agv/planner/map_generator.hpp"
#include "agv/planner/map_io.hpp"
#include "agv/planner/scenario_runner.hpp"
#include "agv/server/vehicle_agent.hpp"
#include "agv/sim/site.hpp"

namespace {

using json = nlohmann::ordered_json;
using namespace agv;
namespace fs = std::filesystem;

constexpr const char* kUsage = R"(agv-sim: scenarios of the simulated world, driven by the real navigation loop

Usage:
  agv-sim run --scenario FILE.json --out DIR [--seed N] [--realtime] [--algo dstarlite|dstar]

The scenario names a map (a Moving AI .map relative to the scenario, or "generate" with kind,
width, height, seed), the hidden boxes and moving obstacles that are not on the map, reflectors
(default: every 4 m along the border), the vehicle's start and goal ([x, y, theta] in metres and
radians) and noise levels; see docker/scenarios/ and docs/simulation.md. The world and the devices
run in real time (--realtime is accepted; a faster-than-real-time clock is not implemented yet).

Writes DIR/summary.json (reachedGoal, collisions, replans, maxTrackingErrorM, rmsTrackingErrorM,
pathLengthM, durationS, replanUs, scanToCommandUs, ...), DIR/map.svg and DIR/tracking.svg. The
last line on stdout is the summary. Exit status: 0 goal reached without collision, 1 not, 2 bad
usage or scenario.
)";

struct ScenarioError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

const json& need(const json& j, const std::string& key, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) throw ScenarioError(where + ": missing key '" + key + "'");
  return j.at(key);
}

double number(const json& j, const std::string& where) {
  if (!j.is_number()) throw ScenarioError(where + ": expected a number, got " + j.dump());
  return j.get<double>();
}

double numberOr(const json& j, const std::string& key, double fallback, const std::string& where) {
  return j.contains(key) ? number(j.at(key), where + "." + key) : fallback;
}

std::vector<double> numbers(const json& j, std::size_t n, const std::string& where) {
  if (!j.is_array() || j.size() != n) throw ScenarioError(where + ": expected an array of " + std::to_string(n) + " numbers");
  std::vector<double> out;
  for (std::size_t i = 0; i < n; ++i) out.push_back(number(j[i], where + "[" + std::to_string(i) + "]"));
  return out;
}

struct Percentiles {
  double median = 0, p99 = 0;
};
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

int run(int argc, char** argv) {
  std::string scenario_file, out_dir, algo = "dstarlite";
  std::uint32_t seed = 1;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument("option " + a + " needs a value");
      return argv[++i];
    };
    if (a == "--scenario") {
      scenario_file = value();
    } else if (a == "--out") {
      out_dir = value();
    } else if (a == "--seed") {
      seed = static_cast<std::uint32_t>(std::stoul(value()));
    } else if (a == "--algo") {
      algo = value();
    } else if (a == "--realtime") {
    } else {
      throw std::invalid_argument("unknown option " + a);
    }
  }
  if (scenario_file.empty() || out_dir.empty()) throw std::invalid_argument("run needs --scenario FILE and --out DIR");
  planner::Algorithm algorithm{};
  if (!planner::parseAlgorithm(algo, algorithm) || algorithm == planner::Algorithm::AStar) {
    throw std::invalid_argument("--algo must be dstarlite or dstar");
  }

  std::ifstream in(scenario_file);
  if (!in) throw ScenarioError(scenario_file + ": cannot open");
  json sc;
  try {
    sc = json::parse(in);
  } catch (const json::parse_error& e) {
    throw ScenarioError(scenario_file + ": not valid JSON at byte " + std::to_string(e.byte));
  }
  const std::string where = scenario_file;
  const double resolution = numberOr(sc, "resolution", 0.30, where);
  const int sub = static_cast<int>(numberOr(sc, "truthSubdivision", 6, where));
  if (sub < 1 || sub > 20) throw ScenarioError(where + ".truthSubdivision: must be 1..20");

  planner::OccupancyGrid known;
  if (sc.contains("map")) {
    const fs::path map = fs::path(scenario_file).parent_path() / need(sc, "map", where).get<std::string>();
    known = planner::loadMovingAiMap(map, resolution);
  } else {
    const json& g = need(sc, "generate", where);
    planner::MapGeneratorOptions o;
    o.kind = g.value("kind", std::string("warehouse")) == "random" ? planner::MapKind::Random : planner::MapKind::Warehouse;
    o.width = static_cast<int>(numberOr(g, "width", 60, where + ".generate"));
    o.height = static_cast<int>(numberOr(g, "height", 40, where + ".generate"));
    o.seed = static_cast<std::uint32_t>(numberOr(g, "seed", seed, where + ".generate"));
    o.density = numberOr(g, "density", 0.1, where + ".generate");
    o.resolution_m = resolution;
    known = planner::generateMap(o);
  }
  const double W = known.width() * resolution, H = known.height() * resolution;

  // Ground truth: the known map at a finer resolution, plus what the vehicle does not know.
  planner::OccupancyGrid truth(known.width() * sub, known.height() * sub, resolution / sub);
  for (int y = 0; y < truth.height(); ++y) {
    for (int x = 0; x < truth.width(); ++x) truth.setCost({x, y}, known.cost({x / sub, y / sub}) >= planner::kInscribedCost &&
                                                                          known.cost({x / sub, y / sub}) != planner::kUnknownCost
                                                                      ? planner::kLethalCost
                                                                      : planner::kFreeCost);
  }
  sim::World world(truth);
  std::vector<sim::HiddenBox> boxes;
  if (sc.contains("hiddenBoxes")) {
    for (std::size_t i = 0; i < sc["hiddenBoxes"].size(); ++i) {
      const std::string w = where + ".hiddenBoxes[" + std::to_string(i) + "]";
      const auto mn = numbers(need(sc["hiddenBoxes"][i], "min", w), 2, w + ".min");
      const auto mx = numbers(need(sc["hiddenBoxes"][i], "max", w), 2, w + ".max");
      boxes.push_back({{mn[0], mn[1]}, {mx[0], mx[1]}});
      world.addBox(boxes.back());
    }
  }
  if (sc.contains("movingObstacles")) {
    for (std::size_t i = 0; i < sc["movingObstacles"].size(); ++i) {
      const json& m = sc["movingObstacles"][i];
      const std::string w = where + ".movingObstacles[" + std::to_string(i) + "]";
      sim::MovingObstacle o;
      o.radius_m = numberOr(m, "radius", 0.3, w);
      o.speed_m_s = numberOr(m, "speed", 0.8, w);
      for (std::size_t k = 0; k < need(m, "waypoints", w).size(); ++k) {
        const auto p = numbers(m["waypoints"][k], 2, w + ".waypoints");
        o.waypoints.push_back({p[0], p[1]});
      }
      world.addMovingObstacle(o);
    }
  }
  if (sc.contains("reflectors")) {
    for (const auto& r : sc["reflectors"]) {
      const auto p = numbers(r, 2, where + ".reflectors");
      world.addReflector({p[0], p[1]});
    }
  } else {
    // On the inner face of the outer wall (one map cell thick), every 4 m.
    const double d = resolution + 0.02;
    for (double x = d; x < W - d; x += 4.0) world.addReflector({x, d}), world.addReflector({x, H - d});
    for (double y = d + 4.0; y < H - d; y += 4.0) world.addReflector({d, y}), world.addReflector({W - d, y});
  }
  const json& veh = need(sc, "vehicle", where);
  const auto start = numbers(need(veh, "start", where + ".vehicle"), 3, where + ".vehicle.start");
  const auto goal = numbers(need(veh, "goal", where + ".vehicle"), 3, where + ".vehicle.goal");
  sim::SimVehicle v;
  v.name = veh.value("name", std::string("agv-1"));
  v.pose = {start[0], start[1], start[2]};
  world.addVehicle(v);

  sim::SiteOptions so;
  const json noise = sc.value("noise", json::object());
  so.nav200.position_noise_m = numberOr(noise, "nav200PositionM", 0.003, where + ".noise");
  so.nav200.heading_noise_rad = numberOr(noise, "nav200HeadingRad", 0.002, where + ".noise");
  so.nav200.dropout_probability = numberOr(noise, "nav200Dropout", 0.0, where + ".noise");
  so.nav200.seed = seed;
  sim::Site site(std::move(world), so);
  const auto endpoints = site.start();

  server::AgentConfig c;
  c.lms151.endpoint = endpoints[0].lms151;
  c.nav200.endpoint = endpoints[0].nav200;
  c.motor.endpoint = endpoints[0].motor;
  c.motor.geometry.wheel_radius_m = v.params.wheel_radius_m;
  c.motor.geometry.gear_ratio = v.params.gear_ratio;
  c.motor.accel_ms = 200;
  c.motor.decel_ms = 200;
  c.map = known;
  c.algorithm = algorithm;
  c.mapper.mount_x_m = v.params.scanner_x_m;
  c.mapper.inflation.inscribed_radius_m = 0.45;
  c.mapper.inflation.inflation_radius_m = 1.2;
  c.follower.max_speed_m_s = numberOr(veh, "maxSpeed", 0.8, where + ".vehicle");
  c.follower.wheel_base_m = v.params.wheel_base_m;
  c.localization.wheel_base_m = v.params.wheel_base_m;
  c.blocked_timeout_s = numberOr(sc, "blockedTimeoutS", 10.0, where);
  server::VehicleAgent agent(c);
  agent.setGoal({goal[0], goal[1], goal[2]});

  const double timeout_s = numberOr(sc, "timeoutS", 180.0, where);
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<planner::Point2> trail;
  std::vector<std::pair<double, double>> tracking;
  std::size_t collisions = 0;
  std::size_t struck_while_stopped = 0;
  bool colliding = false;
  std::size_t seen_errors = 0;
  auto last_progress = t0;
  while (agent.state() != server::AgentState::Arrived && agent.state() != server::AgentState::Failed) {
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (t > timeout_s) break;
    agent.step(std::chrono::milliseconds(100));
    const auto [pose, hit, moving] = site.withWorld([](sim::World& w) {
      const sim::SimVehicle& me = w.vehicles()[0];
      return std::tuple{me.pose, w.collides(0), std::abs(me.left_rpm) + std::abs(me.right_rpm) > 1.0};
    });
    // A contact while the vehicle's wheels turn is a collision; a standing vehicle walked into by
    // a moving obstacle (which does not avoid it) is counted apart.
    if (hit && !colliding) ++(moving ? collisions : struck_while_stopped);
    colliding = hit;
    if (trail.empty() || std::hypot(trail.back().x - pose.x, trail.back().y - pose.y) > 0.05) trail.push_back({pose.x, pose.y});
    while (seen_errors < agent.trackingErrorM().size()) tracking.emplace_back(t, agent.trackingErrorM()[seen_errors++]);
    if (std::chrono::steady_clock::now() - last_progress > std::chrono::seconds(2)) {
      last_progress = std::chrono::steady_clock::now();
      std::fprintf(stderr, "agv-sim: t=%.0f s state %s at (%.2f, %.2f), %llu re-plans\n", t,
                   std::string(server::toString(agent.state())).c_str(), pose.x, pose.y,
                   static_cast<unsigned long long>(agent.replans()));
    }
  }
  const double duration = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double path_length = site.withWorld([](sim::World& w) { return w.vehicles()[0].distance_m; });
  const auto planned = agent.plannedPath();
  const auto sensed = agent.mapper().obstacles();
  agent.shutdown();
  site.stop();

  const auto& errors = agent.trackingErrorM();
  double max_err = 0, sum2 = 0;
  for (double e : errors) {
    max_err = std::max(max_err, e);
    sum2 += e * e;
  }
  const bool reached = agent.state() == server::AgentState::Arrived;
  std::string reason = agent.failureReason();
  if (!reached && reason.empty()) reason = "timeout after " + std::to_string(static_cast<int>(timeout_s)) + " s";
  json summary = {{"scenario", scenario_file},
                  {"algo", algo},
                  {"seed", seed},
                  {"reachedGoal", reached},
                  {"failureReason", reached ? json(nullptr) : json(reason)},
                  {"collisions", collisions},
                  {"struckWhileStopped", struck_while_stopped},
                  {"replans", agent.replans()},
                  {"plansFromScratch", agent.plansFromScratch()},
                  {"emergencyStops", agent.emergencyStops()},
                  {"maxTrackingErrorM", max_err},
                  {"rmsTrackingErrorM", errors.empty() ? 0.0 : std::sqrt(sum2 / static_cast<double>(errors.size()))},
                  {"pathLengthM", path_length},
                  {"durationS", duration},
                  {"replanUs", percentileJson(agent.replanUs())},
                  {"scanToCommandUs", percentileJson(agent.scanToCommandUs())},
                  {"realtime", true}};

  fs::create_directories(out_dir);
  {
    std::ofstream f(fs::path(out_dir) / "summary.json");
    f << summary.dump(2) << '\n';
  }
  {
    // The map: known obstacles hatched, sensed ones hatched red, cost shading from the planner's view.
    const double scale = 40.0;
    std::ofstream f(fs::path(out_dir) / "map.svg");
    f << svgHeader(W, H, scale)
      << "<defs><pattern id=\"h\" width=\"0.1\" height=\"0.1\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(45)\">"
         "<rect width=\"0.1\" height=\"0.1\" fill=\"#999\"/><rect width=\"0.04\" height=\"0.1\" fill=\"#222\"/></pattern>"
         "<pattern id=\"s\" width=\"0.1\" height=\"0.1\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(-45)\">"
         "<rect width=\"0.1\" height=\"0.1\" fill=\"#e99\"/><rect width=\"0.04\" height=\"0.1\" fill=\"#a00\"/></pattern></defs>\n"
      << "<rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n";
    for (int y = 0; y < known.height(); ++y) {
      for (int x = 0; x < known.width(); ++x) {
        const bool fixed = known.cost({x, y}) == planner::kLethalCost;
        const bool seen = sensed.cost({x, y}) == planner::kLethalCost;
        if (!fixed && !seen) continue;
        f << "<rect x=\"" << x * resolution << "\" y=\"" << y * resolution << "\" width=\"" << resolution << "\" height=\""
          << resolution << "\" fill=\"url(#" << (fixed ? "h" : "s") << ")\"/>\n";
      }
    }
    for (const auto& b : boxes) {
      f << "<rect x=\"" << b.min.x << "\" y=\"" << H - b.max.y << "\" width=\"" << b.max.x - b.min.x << "\" height=\""
        << b.max.y - b.min.y << "\" fill=\"none\" stroke=\"#a00\" stroke-width=\"0.03\" stroke-dasharray=\"0.1 0.05\"/>\n";
    }
    auto polyline = [&](const std::vector<planner::Point2>& pts, const char* style) {
      f << "<polyline fill=\"none\" " << style << " points=\"";
      for (const auto& p : pts) f << p.x << ',' << H - p.y << ' ';
      f << "\"/>\n";
    };
    polyline(planned, "stroke=\"#1565c0\" stroke-width=\"0.06\" stroke-linecap=\"round\" stroke-dasharray=\"0.01 0.15\"");
    polyline(trail, "stroke=\"#2e7d32\" stroke-width=\"0.03\"");
    f << "<circle cx=\"" << start[0] << "\" cy=\"" << H - start[1] << "\" r=\"0.15\" fill=\"#2e7d32\"/>\n";
    f << "<circle cx=\"" << goal[0] << "\" cy=\"" << H - goal[1] << "\" r=\"0.15\" fill=\"#1565c0\"/>\n</svg>\n";
  }
  {
    // Tracking error over time (cm), with the +-5 cm band of the paper.
    std::ofstream f(fs::path(out_dir) / "tracking.svg");
    const double tw = std::max(1.0, duration), th = 10.0;  // 0..10 cm
    f << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"800\" height=\"300\" viewBox=\"-2 -1 " << tw + 4 << ' ' << th + 2
      << "\" preserveAspectRatio=\"none\">\n<rect x=\"0\" y=\"0\" width=\"" << tw << "\" height=\"" << th
      << "\" fill=\"#fafafa\" stroke=\"#888\" stroke-width=\"0.02\"/>\n<line x1=\"0\" y1=\"" << th - 5 << "\" x2=\"" << tw
      << "\" y2=\"" << th - 5 << "\" stroke=\"#c62828\" stroke-width=\"0.05\" stroke-dasharray=\"0.3 0.2\"/>\n"
      << "<polyline fill=\"none\" stroke=\"#1565c0\" stroke-width=\"0.05\" points=\"";
    for (const auto& [t, e] : tracking) f << t << ',' << th - std::min(th, e * 100.0) << ' ';
    f << "\"/>\n</svg>\n";
  }
  std::cout << summary.dump() << std::endl;
  return reached && collisions == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  try {
    if (std::string(argv[1]) == "run") return run(argc, argv);
    std::cerr << "agv-sim: error: unknown subcommand '" << argv[1] << "' (run 'agv-sim --help')\n";
  } catch (const std::invalid_argument& e) {
    std::cerr << "agv-sim: error: " << e.what() << " (run 'agv-sim --help')\n";
  } catch (const std::exception& e) {
    std::cerr << "agv-sim: error: " << e.what() << '\n';
  }
  return 2;
}
