// Stations: named poses on the site's map.
#include <nlohmann/json.hpp>

#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {
namespace {

json stationJson(const db::Station& s) {
  return {{"name", s.name}, {"pose", {{"x", s.x}, {"y", s.y}, {"theta", s.theta}}}, {"mapId", s.map_id}};
}

HttpResponse list(Call& c) {
  json items = json::array();
  for (const auto& s : c.ctx.stations->list()) items.push_back(stationJson(s));
  return ok({{"items", items}});
}

HttpResponse add(Call& c) {
  const json b = parseBody(c.request);
  if (!b.contains("name") || !b["name"].is_string() || b["name"].get<std::string>().empty() ||
      b["name"].get<std::string>().size() > 100) {
    throw invalid("'name' must be a name of 1..100 characters", "name");
  }
  if (!b.contains("pose") || !b["pose"].is_object()) throw invalid("missing field 'pose' {x, y, theta}", "pose");
  db::Station s;
  s.name = b["name"].get<std::string>();
  s.x = number(b["pose"], "x", "pose.");
  s.y = number(b["pose"], "y", "pose.");
  s.theta = b["pose"].contains("theta") ? number(b["pose"], "theta", "pose.") : 0.0;
  s.map_id = c.ctx.activeMapId();
  std::string why;
  if (blockedOnSite(c.ctx, {s.x, s.y, s.theta}, why)) {
    throw invalid("the pose is " + why, "pose.x");
  }
  if (!c.ctx.stations->add(s)) throw conflict("a station named '" + s.name + "' exists", "name");
  return ok(stationJson(s), 201);
}

HttpResponse remove(Call& c) {
  const std::string name = urlDecode(c.param("name"));
  if (!c.ctx.stations->remove(name)) throw notFound("no station '" + name + "'");
  return noContent();
}

}  // namespace

void addStationRoutes(RouteTable& t) {
  t.add("GET", "/api/v1/stations", Access::Viewer, "named poses on the map", list);
  t.add("POST", "/api/v1/stations", Access::Operator, "add a station", add);
  t.add("DELETE", "/api/v1/stations/{name}", Access::Operator, "remove a station", remove);
}

}  // namespace agv::server
