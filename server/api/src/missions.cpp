// Missions: create (goal, station or steps; Idempotency-Key), list, get with history, cancel.
#include <nlohmann/json.hpp>

#include "agv/server/auth.hpp"
#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {
namespace {

// The mission and its history as one read (the fleet may move it on between two store calls).
// Lock order: the database's lock may be held when the fleet's is taken (submit below), never the
// other way round (the fleet calls no store while it holds its own lock).
std::pair<std::optional<db::Mission>, std::vector<db::MissionEvent>> withEvents(ApiContext& ctx, std::int64_t id) {
  const auto lock = ctx.db->lock();
  auto m = ctx.missions->get(id);
  std::vector<db::MissionEvent> events;
  if (m) events = ctx.missions->events(id);
  return {std::move(m), std::move(events)};
}

// Steps: "goal" {x, y, theta}, or "station", or "steps" [ {x, y, theta} | {station} ].
std::vector<MissionStep> parseSteps(Call& c, const json& b) {
  std::vector<json> raw;
  std::string where;
  if (b.contains("steps")) {
    if (!b["steps"].is_array() || b["steps"].empty()) throw invalid("'steps' must be a non-empty array", "steps");
    if (b["steps"].size() > 100) throw invalid("at most 100 steps", "steps");
    for (const auto& s : b["steps"]) raw.push_back(s);
    where = "steps";
  } else if (b.contains("goal")) {
    raw.push_back(b["goal"]);
    where = "goal";
  } else if (b.contains("station")) {
    raw.push_back(json{{"station", b["station"]}});
    where = "station";
  } else {
    throw invalid("give a 'goal' {x, y, theta}, a 'station' name or 'steps'", "goal");
  }
  std::vector<MissionStep> steps;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const json& s = raw[i];
    const std::string f = where == "steps" ? "steps[" + std::to_string(i) + "]." : (where == "goal" ? "goal." : "");
    if (!s.is_object()) throw invalid("a step must be an object", where == "steps" ? "steps[" + std::to_string(i) + "]" : where);
    MissionStep st;
    if (s.contains("station")) {
      if (!s["station"].is_string()) throw invalid("'station' must be a name", f + "station");
      const std::string name = s["station"].get<std::string>();
      const auto found = c.ctx.stations->find(name);
      if (!found) throw invalid("no station named '" + name + "'", f + "station");
      st = {found->x, found->y, found->theta, name};
    } else {
      st.x = number(s, "x", f);
      st.y = number(s, "y", f);
      st.theta = s.contains("theta") ? number(s, "theta", f) : 0.0;
      std::string why;
      if (blockedOnSite(c.ctx, {st.x, st.y, st.theta}, why)) {
        throw invalid("the goal (" + std::to_string(st.x) + ", " + std::to_string(st.y) + ") is " + why, f + "x");
      }
    }
    steps.push_back(st);
  }
  return steps;
}

HttpResponse create(Call& c) {
  const json b = parseBody(c.request);
  db::Mission mission;
  mission.steps = FleetManager::encodeSteps(parseSteps(c, b));
  if (b.contains("vehicleId") && !b["vehicleId"].is_null()) {
    if (!b["vehicleId"].is_string() || !c.ctx.fleet->vehicle(b["vehicleId"].get<std::string>())) {
      throw invalid("no vehicle '" + (b["vehicleId"].is_string() ? b["vehicleId"].get<std::string>() : b["vehicleId"].dump()) + "'",
                    "vehicleId");
    }
    mission.requested_vehicle = b["vehicleId"].get<std::string>();
  }
  if (b.contains("priority")) {
    if (!b["priority"].is_number_integer()) throw invalid("'priority' must be an integer", "priority");
    mission.priority = b["priority"].get<std::int64_t>();
    if (mission.priority < -1000 || mission.priority > 1000) throw invalid("'priority' must be -1000..1000", "priority");
  }
  if (b.contains("deadline") && !b["deadline"].is_null()) {
    if (!b["deadline"].is_string()) throw invalid("'deadline' must be an RFC 3339 time, e.g. 2026-12-14T18:00:00Z", "deadline");
    const auto d = parseIso(b["deadline"].get<std::string>());
    if (!d) throw invalid("'deadline' must be an RFC 3339 time, e.g. 2026-12-14T18:00:00Z", "deadline");
    mission.deadline_ms = *d;
  }
  std::optional<std::string> key;
  if (const auto it = c.request.headers.find("idempotency-key"); it != c.request.headers.end()) {
    if (it->second.empty() || it->second.size() > 200) throw badRequest("Idempotency-Key must be 1..200 characters", "Idempotency-Key");
    key = c.caller.name + ":" + it->second;
  }
  std::pair<db::Mission, db::CreateOutcome> created;
  std::vector<db::MissionEvent> events;
  {
    const auto lock = c.ctx.db->lock();
    created = c.ctx.fleet->submit(mission, key, sha256Hex(c.request.body));
    events = c.ctx.missions->events(created.first.id);
  }
  if (created.second == db::CreateOutcome::KeyConflict) {
    throw invalid("this Idempotency-Key was used for another request (mission " + std::to_string(created.first.id) + ")",
                  "Idempotency-Key");
  }
  HttpResponse r = ok(missionJson(created.first, &events), created.second == db::CreateOutcome::Created ? 201 : 200);
  r.headers.emplace_back("Location", "/api/v1/missions/" + std::to_string(created.first.id));
  if (created.second == db::CreateOutcome::Replayed) r.headers.emplace_back("Idempotent-Replayed", "true");
  return r;
}

HttpResponse list(Call& c) {
  const auto& q = c.query;
  db::MissionFilter f;
  if (q.count("state") && !q.at("state").empty()) {
    if (!db::parseMissionState(q.at("state"))) throw badRequest("unknown state '" + q.at("state") + "'", "state");
    f.state = q.at("state");
  }
  if (q.count("vehicleId") && !q.at("vehicleId").empty()) f.vehicle_id = q.at("vehicleId");
  if (q.count("limit")) {
    const auto n = parseId(q.at("limit"));
    if (!n || *n < 1 || *n > 500) throw badRequest("'limit' must be 1..500", "limit");
    f.limit = static_cast<int>(*n);
  }
  if (q.count("cursor") && !q.at("cursor").empty()) {
    const auto cur = parseId(q.at("cursor"));
    if (!cur) throw badRequest("'cursor' is not one this API gave out", "cursor");
    f.before_id = *cur;
  }
  auto list = c.ctx.missions->list({f.state, f.vehicle_id, f.limit + 1, f.before_id});
  const bool more = static_cast<int>(list.size()) > f.limit;
  if (more) list.pop_back();
  json items = json::array();
  for (const auto& m : list) items.push_back(missionJson(m, nullptr));
  return ok({{"items", items}, {"nextCursor", more ? json(std::to_string(list.back().id)) : json(nullptr)}});
}

HttpResponse get(Call& c) {
  const std::string& raw = c.param("id");
  const auto id = parseId(raw);
  if (!id) throw notFound("no mission '" + raw + "'");
  const auto [m, events] = withEvents(c.ctx, *id);
  if (!m) throw notFound("no mission " + raw);
  return ok(missionJson(*m, &events));
}

HttpResponse cancel(Call& c) {
  const std::string& raw = c.param("id");
  const auto id = parseId(raw);
  std::optional<db::Mission> m;
  if (id) m = c.ctx.missions->get(*id);
  if (!m) throw notFound("no mission " + raw);
  if (db::isFinalState(m->state)) throw conflict("mission " + raw + " is " + m->state + " already");
  c.ctx.fleet->cancel(*id, "cancelled by " + c.caller.name);
  const auto [after, events] = withEvents(c.ctx, *id);
  return ok(missionJson(*after, &events));
}

}  // namespace

void addMissionRoutes(RouteTable& t) {
  t.add("POST", "/api/v1/missions", Access::Operator, "a new mission: goal, station or steps; Idempotency-Key", create);
  t.add("GET", "/api/v1/missions", Access::Viewer, "missions newest first: state, vehicleId, limit, cursor", list);
  t.add("GET", "/api/v1/missions/{id}", Access::Viewer, "one mission with its event history", get);
  t.add("POST", "/api/v1/missions/{id}/cancel", Access::Operator, "cancel a mission", cancel);
}

}  // namespace agv::server
