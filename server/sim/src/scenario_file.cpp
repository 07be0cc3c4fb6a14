// Reading scenario and site files (docker/scenarios/, docs/simulation.md) into sim::Scenario: the
// site keys through the site reader (server/core site.hpp), the simulator's own keys here.
#include "agv/sim/scenario_file.hpp"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>

#include "agv/devices/emulators/fault.hpp"
#include "agv/server/site.hpp"
#include "agv/server/site_json.hpp"
#include "agv/sim/site.hpp"

namespace agv::server {

using namespace agv::sim;

namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;
using namespace server::site_json;

SimPose simPose(const planner::Pose2& p) { return {p.x, p.y, p.theta}; }

Scenario parse(const std::string& text, const std::string& where, const fs::path& base_dir, std::uint32_t seed) {
  const json sc = site_json::parse(text, where);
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
  s.truth_subdivision = static_cast<int>(numberOr(sc, "truthSubdivision", 6, where));
  if (s.truth_subdivision < 1 || s.truth_subdivision > 20) throw ScenarioError(where + ".truthSubdivision: must be 1..20");
  // The site: map, vehicles, stations (the same reader as a real site's).
  server::SiteDescription site = server::parseSite(text, where, base_dir, seed);
  s.description = std::move(site.description);
  s.known = std::move(site.map);
  s.blocked_timeout_s = site.blocked_timeout_s;
  const json none = json::object();
  for (std::size_t i = 0; i < site.vehicles.size(); ++i) {
    const server::SiteVehicle& v = site.vehicles[i];
    VehicleSpec spec;
    spec.name = v.name;
    spec.start = simPose(v.start);
    spec.max_speed_m_s = v.body.max_speed_m_s;
    // Its entry in the file, for the goal (checked inside the map by the site reader).
    const bool single = sc.contains("vehicle");
    const json& entry = single && i == 0 ? sc["vehicle"] : sc.contains("vehicles") ? sc["vehicles"].at(i - (single ? 1 : 0)) : none;
    if (entry.contains("goal")) spec.goal = simPose(pose(entry["goal"], where));
    s.vehicles.push_back(std::move(spec));
  }
  for (const auto& st : site.stations) s.stations.push_back({st.name, simPose(st.pose)});
  s.parking = site.parking;
  s.zones = site.zones;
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
  const auto stationNamed = [&](const std::string& name) {
    return std::any_of(s.stations.begin(), s.stations.end(), [&](const Station& st) { return st.name == name; });
  };
  const auto vehicleNamed = [&](const std::string& name) {
    return std::any_of(s.vehicles.begin(), s.vehicles.end(), [&](const VehicleSpec& v) { return v.name == name; });
  };
  if (sc.contains("fleetMissions")) {
    const json& a = array(sc["fleetMissions"], where + ".fleetMissions");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".fleetMissions[" + std::to_string(i) + "]";
      ScriptedMission m;
      m.at_s = numberOr(a[i], "atS", 0.0, w);
      m.station = stringOr(a[i], "station", "", w);
      if (!stationNamed(m.station)) throw ScenarioError(w + ".station: no station named '" + m.station + "'");
      if (a[i].contains("vehicle")) {
        m.vehicle = stringOr(a[i], "vehicle", "", w);
        if (!vehicleNamed(*m.vehicle)) throw ScenarioError(w + ".vehicle: no vehicle named '" + *m.vehicle + "'");
      }
      m.priority = static_cast<std::int64_t>(numberOr(a[i], "priority", 0.0, w));
      s.fleet_missions.push_back(m);
    }
  }
  if (sc.contains("fleetFaults")) {
    const json& a = array(sc["fleetFaults"], where + ".fleetFaults");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".fleetFaults[" + std::to_string(i) + "]";
      ScriptedFault f;
      f.at_s = numberOr(a[i], "atS", 0.0, w);
      f.vehicle = stringOr(a[i], "vehicle", "", w);
      if (!vehicleNamed(f.vehicle)) throw ScenarioError(w + ".vehicle: no vehicle named '" + f.vehicle + "'");
      const auto device = parseDevice(stringOr(a[i], "device", "", w));
      if (!device) throw ScenarioError(w + ".device: lms151, nav200 or motor");
      f.device = *device;
      const auto fault = devices::emulators::parseFault(stringOr(a[i], "fault", "stall", w));
      if (!fault) throw ScenarioError(w + ".fault: stall, disconnect, garbage or corrupt");
      f.fault = *fault;
      f.seconds = numberOr(a[i], "seconds", 1.0, w);
      if (!(f.seconds > 0 && f.seconds <= 3600)) throw ScenarioError(w + ".seconds: 0..3600");
      s.fleet_faults.push_back(f);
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
  const json noise = sc.value("noise", json::object());
  s.noise.nav200_position_m = numberOr(noise, "nav200PositionM", s.noise.nav200_position_m, where + ".noise");
  s.noise.nav200_heading_rad = numberOr(noise, "nav200HeadingRad", s.noise.nav200_heading_rad, where + ".noise");
  s.noise.nav200_dropout = numberOr(noise, "nav200Dropout", s.noise.nav200_dropout, where + ".noise");
  s.timeout_s = numberOr(sc, "timeoutS", s.timeout_s, where);
  return s;
}

}  // namespace

Scenario parseScenario(const std::string& text, const std::string& where, const fs::path& base_dir, std::uint32_t seed) {
  try {
    return parse(text, where, base_dir, seed);
  } catch (const server::SiteError& e) {
    throw ScenarioError(e.what());
  }
}

Scenario loadScenario(const fs::path& file, std::uint32_t seed) {
  std::ifstream in(file);
  if (!in) throw ScenarioError(file.string() + ": cannot open");
  std::stringstream text;
  text << in.rdbuf();
  return parseScenario(text.str(), file.string(), file.parent_path(), seed);
}


}  // namespace agv::server
