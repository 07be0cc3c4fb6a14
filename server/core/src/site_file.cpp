// Reading the site keys of site and scenario files (docker/scenarios/, docs/simulation.md), and
// the real-hardware site file of agvd --config, into a SiteDescription.
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>

#include "agv/planner/map_generator.hpp"
#include "agv/planner/map_io.hpp"
#include "agv/server/site.hpp"
#include "agv/server/site_json.hpp"

namespace agv::server {

namespace site_json {

json parse(const std::string& text, const std::string& where) {
  json sc;
  try {
    sc = json::parse(text);
  } catch (const json::parse_error& e) {
    throw SiteError(where + ": not valid JSON at byte " + std::to_string(e.byte));
  }
  if (!sc.is_object()) throw SiteError(where + ": expected a JSON object");
  return sc;
}

const json& need(const json& j, const std::string& key, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) throw SiteError(where + ": missing key '" + key + "'");
  return j.at(key);
}

double number(const json& j, const std::string& where) {
  if (!j.is_number()) throw SiteError(where + ": expected a number, got " + j.dump());
  return j.get<double>();
}

double numberOr(const json& j, const std::string& key, double fallback, const std::string& where) {
  return j.is_object() && j.contains(key) ? number(j.at(key), where + "." + key) : fallback;
}

std::string stringOr(const json& j, const std::string& key, const std::string& fallback, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) return fallback;
  if (!j.at(key).is_string()) throw SiteError(where + "." + key + ": expected a string");
  return j.at(key).get<std::string>();
}

std::vector<double> numbers(const json& j, std::size_t n, const std::string& where) {
  if (!j.is_array() || j.size() != n) {
    throw SiteError(where + ": expected an array of " + std::to_string(n) + " numbers, got " + j.dump());
  }
  std::vector<double> out;
  for (std::size_t i = 0; i < n; ++i) out.push_back(number(j[i], where + "[" + std::to_string(i) + "]"));
  return out;
}

const json& array(const json& j, const std::string& where) {
  if (!j.is_array()) throw SiteError(where + ": expected an array");
  return j;
}

planner::Pose2 pose(const json& j, const std::string& where) {
  const auto p = numbers(j, 3, where);
  return {p[0], p[1], p[2]};
}

void checkInside(const planner::OccupancyGrid& known, planner::Point2 p, const std::string& where) {
  if (!known.worldToCell(p)) {
    throw SiteError(where + ": (" + std::to_string(p.x) + ", " + std::to_string(p.y) + ") is outside the map");
  }
}

}  // namespace site_json

namespace {

using namespace site_json;
namespace fs = std::filesystem;
using planner::OccupancyGrid;

SiteVehicle vehicle(const json& j, const OccupancyGrid& known, const std::string& where, std::size_t index) {
  SiteVehicle v;
  v.name = stringOr(j, "name", "agv-" + std::to_string(index + 1), where);
  const std::string interface = stringOr(j, "interface", "local", where);
  if (interface == "vda5050") {
    v.vda5050 = Vda5050Link{stringOr(j, "manufacturer", "", where), stringOr(j, "serialNumber", v.name, where)};
    for (const std::string* level : {&v.vda5050->manufacturer, &v.vda5050->serial_number}) {
      if (level->empty() || level->find_first_of("/+#") != std::string::npos) {
        throw SiteError(where + (level == &v.vda5050->manufacturer ? ".manufacturer" : ".serialNumber") + ": '" + *level +
                        "' cannot be a topic level (empty, or with /, + or #)");
      }
    }
  } else if (interface != "local") {
    throw SiteError(where + ".interface: '" + interface + "' is not an interface (local, vda5050)");
  }
  // A VDA 5050 vehicle says where it is itself: its start is optional.
  if (!v.vda5050 || j.contains("start")) {
    v.start = pose(need(j, "start", where), where + ".start");
    checkInside(known, {v.start.x, v.start.y}, where + ".start");
  }
  if (j.contains("goal")) {  // what `agv-sim run` drives to: checked here, kept by the simulator
    const planner::Pose2 goal = pose(j["goal"], where + ".goal");
    checkInside(known, {goal.x, goal.y}, where + ".goal");
  }
  v.body.max_speed_m_s = numberOr(j, "maxSpeed", 0.8, where);
  if (v.body.max_speed_m_s <= 0 || v.body.max_speed_m_s > 2.0) throw SiteError(where + ".maxSpeed: must be in (0, 2] m/s");
  return v;
}

OccupancyGrid knownMap(const json& sc, const std::string& where, const fs::path& base_dir, std::uint32_t seed) {
  const double resolution = numberOr(sc, "resolution", 0.30, where);
  if (resolution < 0.05 || resolution > 1.0) throw SiteError(where + ".resolution: must be 0.05..1 m");
  if (sc.contains("map")) {
    const fs::path map = base_dir / stringOr(sc, "map", "", where);
    try {
      return planner::loadMovingAiMap(map, resolution);
    } catch (const std::exception& e) {
      throw SiteError(where + ".map: " + e.what());
    }
  }
  const json& g = need(sc, "generate", where);
  planner::MapGeneratorOptions o;
  const std::string kind = stringOr(g, "kind", "warehouse", where + ".generate");
  if (kind != "warehouse" && kind != "random") throw SiteError(where + ".generate.kind: warehouse or random");
  o.kind = kind == "random" ? planner::MapKind::Random : planner::MapKind::Warehouse;
  o.width = static_cast<int>(numberOr(g, "width", 60, where + ".generate"));
  o.height = static_cast<int>(numberOr(g, "height", 40, where + ".generate"));
  if (o.width < 8 || o.height < 8 || o.width > 4000 || o.height > 4000) {
    throw SiteError(where + ".generate: width and height must be 8..4000 cells");
  }
  o.seed = static_cast<std::uint32_t>(numberOr(g, "seed", seed, where + ".generate"));
  o.density = numberOr(g, "density", 0.1, where + ".generate");
  o.resolution_m = resolution;
  return planner::generateMap(o);
}

std::string readFile(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw SiteError(file.string() + ": cannot open");
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

/// "P3", "zone 2": a default name (snprintf: GCC 12 warns falsely on literal + std::string here).
static std::string numbered(const char* prefix, std::size_t n) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%s%zu", prefix, n);
  return buf;
}

SiteDescription parseSite(const std::string& text, const std::string& where, const fs::path& base_dir, std::uint32_t seed) {
  const json sc = site_json::parse(text, where);
  SiteDescription s;
  s.description = stringOr(sc, "description", "", where);
  s.map = knownMap(sc, where, base_dir, seed);
  if (sc.contains("vehicle")) s.vehicles.push_back(vehicle(sc["vehicle"], s.map, where + ".vehicle", 0));
  if (sc.contains("vehicles")) {
    const json& a = array(sc["vehicles"], where + ".vehicles");
    for (std::size_t i = 0; i < a.size(); ++i) {
      s.vehicles.push_back(vehicle(a[i], s.map, where + ".vehicles[" + std::to_string(i) + "]", s.vehicles.size()));
    }
  }
  if (s.vehicles.empty()) throw SiteError(where + ": missing key 'vehicle' (or 'vehicles')");
  for (std::size_t i = 0; i < s.vehicles.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k) {
      if (s.vehicles[i].name == s.vehicles[k].name) {
        throw SiteError(where + ": two vehicles are named '" + s.vehicles[i].name + "'");
      }
    }
  }
  if (sc.contains("stations")) {
    const json& a = array(sc["stations"], where + ".stations");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".stations[" + std::to_string(i) + "]";
      SiteStation st{stringOr(a[i], "name", "", w), pose(need(a[i], "pose", w), w + ".pose")};
      if (st.name.empty()) throw SiteError(w + ": missing key 'name'");
      checkInside(s.map, {st.pose.x, st.pose.y}, w + ".pose");
      s.stations.push_back(st);
    }
  }
  if (sc.contains("parking")) {
    const json& a = array(sc["parking"], where + ".parking");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".parking[" + std::to_string(i) + "]";
      SiteStation p{stringOr(a[i], "name", numbered("P", i + 1), w), pose(need(a[i], "pose", w), w + ".pose")};
      checkInside(s.map, {p.pose.x, p.pose.y}, w + ".pose");
      s.parking.push_back(p);
    }
  }
  if (sc.contains("zones")) {
    const json& a = array(sc["zones"], where + ".zones");
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::string w = where + ".zones[" + std::to_string(i) + "]";
      const std::string type = stringOr(a[i], "type", "singleVehicle", w);
      if (type != "singleVehicle" && type != "oneWay" && type != "sameDirection") {
        throw SiteError(w + ".type: '" + type + "' is not a zone type (singleVehicle, oneWay, sameDirection)");
      }
      const auto lo = numbers(need(a[i], "min", w), 2, w + ".min");
      const auto hi = numbers(need(a[i], "max", w), 2, w + ".max");
      if (!(lo[0] < hi[0] && lo[1] < hi[1])) throw SiteError(w + ": min must be below max in x and y");
      SiteZone z{stringOr(a[i], "name", numbered("zone ", i + 1), w), {lo[0], lo[1]}, {hi[0], hi[1]}};
      if (type == "sameDirection") z.type = SiteZone::Type::SameDirection;
      if (type == "oneWay") {
        z.type = SiteZone::Type::OneWay;
        const std::string d = stringOr(a[i], "direction", "", w);
        if (d == "+x") {
          z.direction = {1.0, 0.0};
        } else if (d == "-x") {
          z.direction = {-1.0, 0.0};
        } else if (d == "+y") {
          z.direction = {0.0, 1.0};
        } else if (d == "-y") {
          z.direction = {0.0, -1.0};
        } else {
          throw SiteError(w + ".direction: " + (d.empty() ? std::string("missing") : "'" + d + "' is not") +
                          " a direction of a one-way aisle (+x, -x, +y, -y)");
        }
      }
      s.zones.push_back(z);
    }
  }
  s.blocked_timeout_s = numberOr(sc, "blockedTimeoutS", s.blocked_timeout_s, where);
  return s;
}

SiteDescription loadSiteFile(const fs::path& file) {
  const std::string text = readFile(file);
  const std::string where = file.string();
  SiteDescription site = parseSite(text, where, file.parent_path());
  site.name = file.stem().string();
  const json j = json::parse(text);
  const auto& list = j.contains("vehicles") ? j["vehicles"] : json::array({j.value("vehicle", json::object())});
  for (std::size_t i = 0; i < list.size() && i < site.vehicles.size(); ++i) {
    if (site.vehicles[i].vda5050) continue;  // reached over MQTT: no devices of its own here
    const std::string w = where + (j.contains("vehicles") ? ".vehicles[" + std::to_string(i) + "]" : ".vehicle") + ".devices";
    if (!list[i].contains("devices") || !list[i]["devices"].is_object()) {
      throw SiteError(w + ": missing (agvd --config needs each vehicle's device URIs; --sim simulates them)");
    }
    const auto& d = list[i]["devices"];
    DeviceUris& u = site.vehicles[i].devices;
    for (auto [key, out] : {std::pair{"lms151", &u.lms151}, std::pair{"nav200", &u.nav200}, std::pair{"motor", &u.motor}}) {
      if (!d.contains(key) || !d[key].is_string()) throw SiteError(w + "." + key + ": missing device URI");
      *out = d[key].get<std::string>();
      if (out->rfind("tcp://", 0) != 0 && out->rfind("serial://", 0) != 0) {
        throw SiteError(w + "." + key + ": '" + *out + "' is not tcp://HOST:PORT or serial:///dev/...");
      }
    }
  }
  return site;
}

AgentConfig agentConfig(const SiteDescription& site, std::size_t i, planner::Algorithm algorithm) {
  const SiteVehicle& v = site.vehicles.at(i);
  AgentConfig c = agentConfigFor(v.body, site.map, algorithm, site.blocked_timeout_s);
  c.lms151.endpoint = v.devices.lms151;
  c.nav200.endpoint = v.devices.nav200;
  c.motor.endpoint = v.devices.motor;
  return c;
}

}  // namespace agv::server
