// Vehicles: the fleet's snapshots (from memory) and the operator's actions.
#include <nlohmann/json.hpp>

#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {
namespace {

HttpResponse list(Call& c) {
  // The bytes the stream hub serialized this tick (at most 100 ms old), else fresh ones. The hub's
  // array is nlohmann-json output; only the wrapping object is put around it here.
  if (const auto items = c.ctx.stream ? c.ctx.stream->vehiclesItems() : nullptr) {
    HttpResponse r;
    r.body.reserve(items->size() + 10);
    r.body.append("{\"items\":").append(*items).append("}");
    return r;
  }
  json items = json::array();
  for (auto* v : c.ctx.fleet->vehicles()) items.push_back(vehicleJson(*c.ctx.fleet, *v, false));
  return ok({{"items", items}});
}

auto& vehicle(Call& c) {
  auto* v = c.ctx.fleet->vehicle(c.param("id"));
  if (!v) throw notFound("no vehicle '" + c.param("id") + "'");
  return *v;
}

HttpResponse get(Call& c) {
  auto& v = vehicle(c);
  return ok(vehicleJson(*c.ctx.fleet, v, true));
}

HttpResponse action(Call& c) {
  auto& v = vehicle(c);
  const json b = parseBody(c.request);
  if (!b.contains("action") || !b["action"].is_string()) throw invalid("missing field 'action' (pause, resume, stop, resetError)", "action");
  const std::string action = b["action"].get<std::string>();
  if (action == "resetError") {  // through the vehicle's loop: refused while the board reports a fault
    if (const auto refused = v.resetError()) throw conflict("resetError refused: " + *refused, "action");
    return ok({{"vehicleId", v.id()}, {"action", action}, {"accepted", true}}, 202);
  }
  if (const auto err = c.ctx.fleet->vehicleAction(v.id(), action, c.caller.name)) throw invalid(*err, "action");
  return ok({{"vehicleId", v.id()}, {"action", action}, {"accepted", true}}, 202);
}

}  // namespace

void addVehicleRoutes(RouteTable& t) {
  t.add("GET", "/api/v1/vehicles", Access::Viewer, "every vehicle: pose, speed, state, mission, links, localization", list)
      .from_memory = true;
  t.add("GET", "/api/v1/vehicles/{id}", Access::Viewer, "one vehicle, with its planned path", get).from_memory = true;
  t.add("POST", "/api/v1/vehicles/{id}/actions", Access::Operator, "pause, resume, stop, resetError", action);
}

}  // namespace agv::server
