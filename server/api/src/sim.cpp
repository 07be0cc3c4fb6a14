// Simulation only (--sim): obstacles dropped into the world (not the map) and device faults, through
// the site's SimControl. On real devices (no SimControl) the routes answer 409.
#include <nlohmann/json.hpp>

#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {
namespace {

HttpResponse obstacles(Call& c) {
  ApiContext& ctx = c.ctx;
  if (ctx.sim == nullptr) {
    throw conflict("agvd runs real devices, not a simulation: there is no world to drop obstacles into");
  }
  const json b = parseBody(c.request);
  const auto onMap = [&](double x, double y, const std::string& field) {
    std::string why;
    if (blockedOnSite(ctx, {x, y, 0}, why) && why == "outside the map") {
      throw invalid("(" + std::to_string(x) + ", " + std::to_string(y) + ") is outside the map", field);
    }
  };
  const std::string type = b.contains("type") && b["type"].is_string() ? b["type"].get<std::string>() : "box";
  if (type == "moving") {
    // A person walking a closed loop of waypoints, at `speed`, with `radius`.
    if (!b.contains("waypoints") || !b["waypoints"].is_array() || b["waypoints"].size() < 2 || b["waypoints"].size() > 64) {
      throw invalid("'waypoints' must be 2..64 points [x, y]", "waypoints");
    }
    std::vector<std::pair<double, double>> pts;
    for (const auto& w : b["waypoints"]) {
      if (!w.is_array() || w.size() != 2 || !w[0].is_number() || !w[1].is_number()) {
        throw invalid("each waypoint must be [x, y] in metres", "waypoints");
      }
      pts.emplace_back(w[0].get<double>(), w[1].get<double>());
      onMap(pts.back().first, pts.back().second, "waypoints");
    }
    const double radius = b.contains("radius") ? number(b, "radius", "") : 0.25;
    const double speed = b.contains("speed") ? number(b, "speed", "") : 0.6;
    if (radius < 0.05 || radius > 2.0) throw invalid("'radius' must be 0.05..2 m", "radius");
    if (speed <= 0.0 || speed > 3.0) throw invalid("'speed' must be in (0, 3] m/s", "speed");
    ctx.sim->addWalker(pts, radius, speed);
    return ok({{"type", "moving"}, {"waypoints", b["waypoints"]}, {"radius", radius}, {"speed", speed}}, 201);
  }
  if (type != "box") throw invalid("'type' must be box or moving", "type");
  const double x = number(b, "x", ""), y = number(b, "y", "");
  const double size = b.contains("size") ? number(b, "size", "") : 0.6;
  if (size <= 0.05 || size > 5.0) throw invalid("'size' must be 0.05..5 m", "size");
  onMap(x, y, "x");
  ctx.sim->dropBox(x, y, size);
  return ok({{"type", "box"}, {"x", x}, {"y", y}, {"size", size}}, 201);
}

HttpResponse faults(Call& c) {
  ApiContext& ctx = c.ctx;
  if (ctx.sim == nullptr) throw conflict("agvd runs real devices, not a simulation");
  const json b = parseBody(c.request);
  for (const char* k : {"vehicleId", "device", "fault"}) {
    if (!b.contains(k) || !b[k].is_string()) throw invalid(std::string("missing field '") + k + "'", k);
  }
  const double seconds = b.contains("seconds") ? number(b, "seconds", "") : 3.0;
  if (seconds <= 0 || seconds > 600) throw invalid("'seconds' must be in (0, 600]", "seconds");
  const std::string vid = b["vehicleId"].get<std::string>();
  if (!ctx.fleet->vehicle(vid)) throw invalid("no vehicle '" + vid + "'", "vehicleId");
  const auto err = ctx.sim->injectFault(vid, b["device"].get<std::string>(), b["fault"].get<std::string>(), seconds);
  if (err) throw invalid(*err, err->find("device") != std::string::npos ? "device" : "fault");
  return ok({{"vehicleId", vid}, {"device", b["device"]}, {"fault", b["fault"]}, {"seconds", seconds}}, 202);
}

}  // namespace

void addSimRoutes(RouteTable& t) {
  t.add("POST", "/api/v1/sim/obstacles", Access::Operator,
        "simulation only: drop a hidden box, or a person walking waypoints, into the world", obstacles);
  t.add("POST", "/api/v1/sim/faults", Access::Operator, "simulation only: stall or disconnect a vehicle's emulated device", faults);
}

}  // namespace agv::server
