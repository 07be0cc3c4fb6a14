// Reading scenario and site files (docker/scenarios/, docs/simulation.md) into sim::Scenario.
#include "agv/sim/scenario_file.hpp"

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "agv/planner/map_generator.hpp"
#include "agv/planner/map_io.hpp"

namespace agv::server {

using namespace agv::sim;

namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;
using planner::OccupancyGrid;

const json& need(const json& j, const std::string& key, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) throw ScenarioError(where + ": missing key '" + key + "'");
  return j.at(key);
}

double number(const json& j, const std::string& where) {
  if (!j.is_number()) throw ScenarioError(where + ": expected a number, got " + j.dump());
  return j.get<double>();
}

double numberOr(const json& j, const std::string& key, double fallback, const std::string& where) {
  return j.is_object() && j.contains(key) ? number(j.at(key), where + "." + key) : fallback;
}

std::string stringOr(const json& j, const std::string& key, const std::string& fallback, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) return fallback;
  if (!j.at(key).is_string()) throw ScenarioError(where + "." + key + ": expected a string");
  return j.at(key).get<std::string>();
}

std::vector<double> numbers(const json& j, std::size_t n, const std::string& where) {
  if (!j.is_array() || j.size() != n) {
    throw ScenarioError(where + ": expected an array of " + std::to_string(n) + " numbers, got " + j.dump());
  }
  std::vector<double> out;
  for (std::size_t i = 0; i < n; ++i) out.push_back(number(j[i], where + "[" + std::to_string(i) + "]"));
  return out;
}

const json& array(const json& j, const std::string& where) {
  if (!j.is_array()) throw ScenarioError(where + ": expected an array");
  return j;
}

SimPose pose(const json& j, const std::string& where) {
  const auto p = numbers(j, 3, where);
  return {p[0], p[1], p[2]};
}

void checkInside(const OccupancyGrid& known, Point2 p, const std::string& where) {
  if (!known.worldToCell(p)) {
    throw ScenarioError(where + ": (" + std::to_string(p.x) + ", " + std::to_string(p.y) + ") is outside the map");
  }
}

VehicleSpec vehicle(const json& j, const OccupancyGrid& known, const std::string& where, std::size_t index) {
  VehicleSpec v;
  v.name = stringOr(j, "name", "agv-" + std::to_string(index + 1), where);
  v.start = pose(need(j, "start", where), where + ".start");
  checkInside(known, {v.start.x, v.start.y}, where + ".start");
  if (j.contains("goal")) {
    v.goal = pose(j["goal"], where + ".goal");
    checkInside(known, {v.goal->x, v.goal->y}, where + ".goal");
  }
  v.max_speed_m_s = numberOr(j, "maxSpeed", 0.8, where);
  if (v.max_speed_m_s <= 0 || v.max_speed_m_s > 2.0) throw ScenarioError(where + ".maxSpeed: must be in (0, 2] m/s");
  return v;
}

}  // namespace

Scenario parseScenario(const std::string& text, const std::string& where, const fs::path& base_dir, std::uint32_t seed) {
  json sc;
  try {
    sc = json::parse(text);
  } catch (const json::parse_error& e) {
    throw ScenarioError(where + ": not valid JSON at byte " + std::to_string(e.byte));
  }
  if (!sc.is_object()) throw ScenarioError(where + ": expected a JSON object");
  if (sc.contains("random")) {
    const json& r = sc["random"];
    const std::string w = where + ".random";
    RandomScenarioOptions o;
    o.width_m = numberOr(r, "width", o.width_m, w);
    o.height_m = numberOr(r, "height", o.height_m, w);
    o.machines = static_cast<int>(numberOr(r, "machines", o.machines, w));
    o.hidden_boxes = static_cast<int>(numberOr(r, "hiddenBoxes", o.hidden_boxes, w));
    o.moving = static_cast<int>(numberOr(r, "movingObstacles", o.moving, w));
    o.max_speed_m_s = numberOr(r, "maxSpeed", o.max_speed_m_s, w);
    if (r.contains("unreachable")) {
      if (!r["unreachable"].is_boolean()) throw ScenarioError(w + ".unreachable: expected true or false");
      o.unreachable = r["unreachable"].get<bool>();
    }
    if (o.width_m < 6 || o.height_m < 6 || o.width_m > 200 || o.height_m > 200) {
      throw ScenarioError(w + ": width and height must be 6..200 m");
    }
    Scenario s = randomScenario(static_cast<std::uint32_t>(numberOr(r, "seed", seed, w)), o);
    s.timeout_s = numberOr(sc, "timeoutS", s.timeout_s, where);
    return s;
  }

  Scenario s;
  s.description = stringOr(sc, "description", "", where);
  const double resolution = numberOr(sc, "resolution", 0.30, where);
  if (resolution < 0.05 || resolution > 1.0) throw ScenarioError(where + ".resolution: must be 0.05..1 m");
  s.truth_subdivision = static_cast<int>(numberOr(sc, "truthSubdivision", 6, where));
  if (s.truth_subdivision < 1 || s.truth_subdivision > 20) throw ScenarioError(where + ".truthSubdivision: must be 1..20");
  if (sc.contains("map")) {
    const fs::path map = base_dir / stringOr(sc, "map", "", where);
    try {
      s.known = planner::loadMovingAiMap(map, resolution);
    } catch (const std::exception& e) {
      throw ScenarioError(where + ".map: " + e.what());
    }
  } else {
    const json& g = need(sc, "generate", where);
    planner::MapGeneratorOptions o;
    const std::string kind = stringOr(g, "kind", "warehouse", where + ".generate");
    if (kind != "warehouse" && kind != "random") throw ScenarioError(where + ".generate.kind: warehouse or random");
    o.kind = kind == "random" ? planner::MapKind::Random : planner::MapKind::Warehouse;
    o.width = static_cast<int>(numberOr(g, "width", 60, where + ".generate"));
    o.height = static_cast<int>(numberOr(g, "height", 40, where + ".generate"));
    if (o.width < 8 || o.height < 8 || o.width > 4000 || o.height > 4000) {
      throw ScenarioError(where + ".generate: width and height must be 8..4000 cells");
    }
    o.seed = static_cast<std::uint32_t>(numberOr(g, "seed", seed, where + ".generate"));
    o.density = numberOr(g, "density", 0.1, where + ".generate");
    o.resolution_m = resolution;
    s.known = planner::generateMap(o);
  }
  if (sc.contains("hiddenBoxes")) {
    const json& a = array(sc["hiddenBoxes"], where + ".hiddenBoxes");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".hiddenBoxes[" + std::to_string(i) + "]";
      const auto mn = numbers(need(a[i], "min", w), 2, w + ".min");
      const auto mx = numbers(need(a[i], "max", w), 2, w + ".max");
      if (mx[0] <= mn[0] || mx[1] <= mn[1]) throw ScenarioError(w + ": max must be greater than min");
      s.boxes.push_back({{mn[0], mn[1]}, {mx[0], mx[1]}});
    }
  }
  if (sc.contains("movingObstacles")) {
    const json& a = array(sc["movingObstacles"], where + ".movingObstacles");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".movingObstacles[" + std::to_string(i) + "]";
      MovingObstacle o;
      o.radius_m = numberOr(a[i], "radius", 0.3, w);
      o.speed_m_s = numberOr(a[i], "speed", 0.8, w);
      const json& wp = array(need(a[i], "waypoints", w), w + ".waypoints");
      for (std::size_t k = 0; k < wp.size(); ++k) {
        const auto p = numbers(wp[k], 2, w + ".waypoints[" + std::to_string(k) + "]");
        o.waypoints.push_back({p[0], p[1]});
      }
      if (o.waypoints.size() < 2) throw ScenarioError(w + ".waypoints: at least two");
      s.moving.push_back(o);
    }
  }
  if (sc.contains("reflectors")) {
    const json& a = array(sc["reflectors"], where + ".reflectors");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const auto p = numbers(a[i], 2, where + ".reflectors[" + std::to_string(i) + "]");
      s.reflectors.push_back({p[0], p[1]});
    }
  } else {
    s.reflectors = borderReflectors(s.known);
  }
  if (sc.contains("vehicle")) s.vehicles.push_back(vehicle(sc["vehicle"], s.known, where + ".vehicle", 0));
  if (sc.contains("vehicles")) {
    const json& a = array(sc["vehicles"], where + ".vehicles");
    for (std::size_t i = 0; i < a.size(); ++i) {
      s.vehicles.push_back(vehicle(a[i], s.known, where + ".vehicles[" + std::to_string(i) + "]", s.vehicles.size()));
    }
  }
  if (s.vehicles.empty()) throw ScenarioError(where + ": missing key 'vehicle' (or 'vehicles')");
  for (std::size_t i = 0; i < s.vehicles.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k) {
      if (s.vehicles[i].name == s.vehicles[k].name) {
        throw ScenarioError(where + ": two vehicles are named '" + s.vehicles[i].name + "'");
      }
    }
  }
  if (sc.contains("stations")) {
    const json& a = array(sc["stations"], where + ".stations");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".stations[" + std::to_string(i) + "]";
      Station st{stringOr(a[i], "name", "", w), pose(need(a[i], "pose", w), w + ".pose")};
      if (st.name.empty()) throw ScenarioError(w + ": missing key 'name'");
      checkInside(s.known, {st.pose.x, st.pose.y}, w + ".pose");
      s.stations.push_back(st);
    }
  }
  const json noise = sc.value("noise", json::object());
  s.noise.nav200_position_m = numberOr(noise, "nav200PositionM", s.noise.nav200_position_m, where + ".noise");
  s.noise.nav200_heading_rad = numberOr(noise, "nav200HeadingRad", s.noise.nav200_heading_rad, where + ".noise");
  s.noise.nav200_dropout = numberOr(noise, "nav200Dropout", s.noise.nav200_dropout, where + ".noise");
  s.timeout_s = numberOr(sc, "timeoutS", s.timeout_s, where);
  s.blocked_timeout_s = numberOr(sc, "blockedTimeoutS", s.blocked_timeout_s, where);
  return s;
}

Scenario loadScenario(const fs::path& file, std::uint32_t seed) {
  std::ifstream in(file);
  if (!in) throw ScenarioError(file.string() + ": cannot open");
  std::stringstream text;
  text << in.rdbuf();
  return parseScenario(text.str(), file.string(), file.parent_path(), seed);
}


}  // namespace agv::server

namespace agv::server {

SiteConfig loadSiteConfig(const std::filesystem::path& file) {
  SiteConfig c;
  c.site = loadScenario(file);
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  const auto j = nlohmann::json::parse(text.str(), nullptr, false);
  const std::string where = file.string();
  const auto& list = j.contains("vehicles") ? j["vehicles"] : nlohmann::json::array({j.value("vehicle", nlohmann::json::object())});
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string w = where + (j.contains("vehicles") ? ".vehicles[" + std::to_string(i) + "]" : ".vehicle") + ".devices";
    if (!list[i].contains("devices") || !list[i]["devices"].is_object()) {
      throw sim::ScenarioError(w + ": missing (agvd --config needs each vehicle's device URIs; --sim simulates them)");
    }
    const auto& d = list[i]["devices"];
    DeviceUris u;
    for (auto [key, out] : {std::pair{"lms151", &u.lms151}, std::pair{"nav200", &u.nav200}, std::pair{"motor", &u.motor}}) {
      if (!d.contains(key) || !d[key].is_string()) throw sim::ScenarioError(w + "." + key + ": missing device URI");
      *out = d[key].get<std::string>();
      if (out->rfind("tcp://", 0) != 0 && out->rfind("serial://", 0) != 0) {
        throw sim::ScenarioError(w + "." + key + ": '" + *out + "' is not tcp://HOST:PORT or serial:///dev/...");
      }
    }
    c.devices.push_back(u);
  }
  return c;
}

}  // namespace agv::server
