#include "agv/server/api.hpp"
#include "agv/server/json_codec.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <fstream>
#include <sstream>

#include "agv/planner/map_io.hpp"
#include "agv/server/auth.hpp"

namespace agv::server {


namespace {


/// A client error: becomes application/problem+json.
struct Problem {
  int status;
  std::string title;
  std::string detail;
  std::string field;
};

HttpResponse problem(const Problem& p) { return problemJson(p.status, p.title, p.detail, p.field); }

Problem badRequest(const std::string& detail, const std::string& field = {}) { return {400, "Bad Request", detail, field}; }
Problem invalid(const std::string& detail, const std::string& field) { return {422, "Unprocessable Entity", detail, field}; }
Problem notFound(const std::string& detail) { return {404, "Not Found", detail, {}}; }

HttpResponse ok(const json& j, int status = 200) {
  HttpResponse r;
  r.status = status;
  r.body = j.dump();
  return r;
}

json parseBody(const HttpRequest& req) {
  if (req.body.empty()) throw badRequest("the request has no body; expected a JSON object");
  json j = json::parse(req.body, nullptr, false);
  if (j.is_discarded()) throw badRequest("the body is not valid JSON");
  if (!j.is_object()) throw badRequest("the body must be a JSON object");
  return j;
}

double number(const json& j, const std::string& key, const std::string& where) {
  if (!j.contains(key)) throw invalid("missing field '" + key + "'", where + key);
  if (!j[key].is_number()) throw invalid("'" + key + "' must be a number", where + key);
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) throw invalid("'" + key + "' must be finite", where + key);
  return v;
}

std::vector<std::string> split(const std::string& path) {
  std::vector<std::string> out;
  std::string part;
  for (char c : path) {
    if (c == '/') {
      if (!part.empty()) out.push_back(part);
      part.clear();
    } else {
      part += c;
    }
  }
  if (!part.empty()) out.push_back(part);
  return out;
}

std::string urlDecode(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else if (s[i] == '+') {
      out += ' ';
    } else {
      out += s[i];
    }
  }
  return out;
}

std::map<std::string, std::string> query(const std::string& target) {
  std::map<std::string, std::string> q;
  const auto pos = target.find('?');
  if (pos == std::string::npos) return q;
  std::string rest = target.substr(pos + 1);
  std::stringstream ss(rest);
  std::string item;
  while (std::getline(ss, item, '&')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos) {
      q[urlDecode(item)] = "";
    } else {
      q[urlDecode(item.substr(0, eq))] = urlDecode(item.substr(eq + 1));
    }
  }
  return q;
}

std::optional<std::int64_t> parseId(const std::string& s) {
  if (s.empty() || s.size() > 18 || !std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return std::nullopt;
  }
  return std::stoll(s);
}

std::optional<std::string> base64Decode(const std::string& in) {
  std::string out;
  int value = 0, bits = -8;
  for (unsigned char c : in) {
    int d;
    if (c >= 'A' && c <= 'Z') {
      d = c - 'A';
    } else if (c >= 'a' && c <= 'z') {
      d = c - 'a' + 26;
    } else if (c >= '0' && c <= '9') {
      d = c - '0' + 52;
    } else if (c == '+') {
      d = 62;
    } else if (c == '/') {
      d = 63;
    } else if (c == '=' || c == '\n' || c == '\r') {
      continue;
    } else {
      return std::nullopt;
    }
    value = (value << 6) | d;
    bits += 6;
    if (bits >= 0) {
      out.push_back(static_cast<char>((value >> bits) & 0xFF));
      bits -= 8;
    }
  }
  return out;
}

struct RouteSpec {
  const char* method;
  const char* path;
  const char* summary;
};

constexpr RouteSpec kRoutes[] = {
    {"GET", "/healthz", "liveness: the process answers (no key)"},
    {"GET", "/readyz", "readiness: database open, vehicles' links"},
    {"GET", "/metrics", "Prometheus text format"},
    {"GET", "/api/v1/openapi.json", "this document"},
    {"GET", "/api/v1/session", "the caller: key name, role; whether the site is simulated"},
    {"GET", "/api/v1/vehicles", "every vehicle: pose, speed, state, mission, links, localization"},
    {"GET", "/api/v1/vehicles/{id}", "one vehicle, with its planned path"},
    {"POST", "/api/v1/vehicles/{id}/actions", "pause, resume, stop, resetError"},
    {"POST", "/api/v1/missions", "a new mission: goal, station or steps; Idempotency-Key"},
    {"GET", "/api/v1/missions", "missions newest first: state, vehicleId, limit, cursor"},
    {"GET", "/api/v1/missions/{id}", "one mission with its event history"},
    {"POST", "/api/v1/missions/{id}/cancel", "cancel a mission"},
    {"GET", "/api/v1/maps", "maps (metadata)"},
    {"POST", "/api/v1/maps", "import a map: Moving AI .map text, or JSON {name, yaml, pgm (base64)} of a ROS map"},
    {"GET", "/api/v1/maps/{id}", "one map's metadata"},
    {"GET", "/api/v1/maps/{id}/grid", "the grid: one cost byte per cell, rows from the top"},
    {"GET", "/api/v1/stations", "named poses on the map"},
    {"POST", "/api/v1/stations", "add a station"},
    {"DELETE", "/api/v1/stations/{name}", "remove a station"},
    {"GET", "/api/v1/keys", "API keys (admin; never the secrets)"},
    {"POST", "/api/v1/keys", "a new API key (admin; the secret is shown once)"},
    {"DELETE", "/api/v1/keys/{id}", "revoke an API key (admin)"},
    {"POST", "/api/v1/sim/obstacles", "simulation only: drop a hidden box, or a person walking waypoints, into the world"},
    {"POST", "/api/v1/sim/faults", "simulation only: stall or disconnect a vehicle's emulated device"},
};

json openApi(const std::string& version) {
  json paths = json::object();
  for (const auto& r : kRoutes) {
    std::string method = r.method;
    std::transform(method.begin(), method.end(), method.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    json op = {{"summary", r.summary}, {"responses", {{"200", {{"description", "OK"}}}, {"default", {{"description", "application/problem+json"}}}}}};
    if (std::string(r.path) != "/healthz") op["security"] = json::array({{{"bearer", json::array()}}});
    paths[r.path][method] = op;
  }
  return {{"openapi", "3.0.3"},
          {"info", {{"title", "agvd"}, {"version", version}}},
          {"components", {{"securitySchemes", {{"bearer", {{"type", "http"}, {"scheme", "bearer"}}}}}}},
          {"paths", paths}};
}

}  // namespace

HttpResponse problemJson(int status, const std::string& title, const std::string& detail, const std::string& field) {
  json j = {{"type", "about:blank"}, {"title", title}, {"status", status}, {"detail", detail}};
  if (!field.empty()) j["field"] = field;
  HttpResponse r;
  r.status = status;
  r.content_type = "application/problem+json";
  r.body = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}

std::vector<std::string> Api::routes() {
  std::vector<std::string> out;
  for (const auto& r : kRoutes) out.push_back(std::string(r.method) + " " + r.path);
  return out;
}

Api::Api(ApiContext context) : ctx_(std::move(context)) {
  if (ctx_.keys) {
    std::lock_guard lock(*ctx_.db_mutex);
    for (const auto& k : ctx_.keys->list()) {
      if (!k.revoked_ms) keys_.add(k.id, k.name, k.role, k.key_hash);
    }
  }
}

bool Api::touchesDatabase(const HttpRequest& req) {
  if (req.method != "GET") return true;
  const std::string path = req.target.substr(0, req.target.find('?'));
  const auto p = split(path);
  if (path == "/healthz") return false;
  if (p.size() < 3 || p[0] != "api" || p[1] != "v1") return true;
  // Answered from memory (the fleet's snapshots, the key ring): on the I/O threads.
  if (p.size() == 3) return !(p[2] == "vehicles" || p[2] == "session" || p[2] == "openapi.json");
  return !(p.size() == 4 && p[2] == "vehicles");
}

Api::Caller Api::authenticate(const HttpRequest& req) {
  Caller c;
  if (const auto wait = throttle_.refusedFor(req.remote_address); wait.count() > 0) {
    c.retry_after = wait;
    return c;
  }
  const auto it = req.headers.find("authorization");
  if (it == req.headers.end()) return c;
  const std::string& h = it->second;
  const auto k = h.size() > 7 && h.compare(0, 7, "Bearer ") == 0 ? keys_.find(h.substr(7)) : std::nullopt;
  if (!k) {
    throttle_.failed(req.remote_address);
    return c;
  }
  c.name = k->name;
  c.role = k->role;
  return c;
}

HttpResponse Api::handle(const HttpRequest& req) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string route = "unmatched";
  HttpResponse r;
  try {
    r = dispatch(req, route);
  } catch (const Problem& p) {
    r = problem(p);
  } catch (const db::DbError& e) {
    // A full disk or a read-only data directory: the transaction rolled back, nothing was
    // written; the client may retry once the operator has made room.
    r = problem({503, "Service Unavailable", std::string("database: ") + e.what(), {}});
    if (ctx_.log) ctx_.log("error", req.method + " " + req.target.substr(0, 200) + " answered 503: database: " + e.what());
  } catch (const std::exception& e) {
    r = problem({500, "Internal Server Error", e.what(), {}});
    if (ctx_.log) ctx_.log("error", req.method + " " + req.target.substr(0, 200) + " answered 500: " + e.what());
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::lock_guard lock(metrics_mutex_);
  if (req.method != "GET" && req.method != "HEAD") {
    if (r.status == 503 && route != "unmatched") {
      write_error_ = r.body.size() > 300 ? r.body.substr(0, 300) : r.body;
      write_error_at_ = std::chrono::steady_clock::now();
    } else if (r.status < 400) {
      write_error_.clear();
    }
  }
  ++requests_[route + " " + std::to_string(r.status)];
  auto& l = latency_[route];
  l.first += s;
  ++l.second;
  return r;
}

HttpResponse Api::dispatch(const HttpRequest& req, std::string& route) {
  const std::string path = req.target.substr(0, req.target.find('?'));
  const auto parts = split(path);
  const auto q = query(req.target);
  const std::string& m = req.method;

  if (path == "/healthz") {
    route = "GET /healthz";
    if (m != "GET") throw Problem{405, "Method Not Allowed", "use GET", {}};
    return ok({{"status", "ok"}});
  }

  // Everything else needs a key.
  const Caller caller = authenticate(req);
  if (caller.retry_after.count() > 0) {
    route = "auth";
    HttpResponse r = problem({429, "Too Many Requests",
                              "too many failed authentications from " + req.remote_address + "; try again in " +
                                  std::to_string((caller.retry_after.count() + 999) / 1000) + " s",
                              "Authorization"});
    r.headers.emplace_back("Retry-After", std::to_string((caller.retry_after.count() + 999) / 1000));
    return r;
  }
  if (caller.role.empty()) {
    route = "auth";
    HttpResponse r = problem({401, "Unauthorized",
                              req.headers.count("authorization") ? "the API key is not valid (or was revoked)"
                                                                  : "send an API key: Authorization: Bearer KEY",
                              "Authorization"});
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  const auto need = [&](const std::string& role) {
    if (roleRank(caller.role) < roleRank(role)) {
      throw Problem{403, "Forbidden", "this needs the " + role + " role; the key '" + caller.name + "' is " + caller.role, {}};
    }
  };

  if (path == "/readyz") {
    route = "GET /readyz";
    json links = json::object();
    bool ready = true;
    for (auto* v : ctx_.fleet->vehicles()) {
      const auto s = v->snapshot();
      links[v->id()] = s.state == "offline" ? "offline" : "up";
      ready = ready && s.state != "offline";
    }
    {
      std::lock_guard lock(*ctx_.db_mutex);
      ctx_.db->schemaVersion();  // throws when the database is gone
    }
    json database = "ok";
    {
      std::lock_guard lock(metrics_mutex_);
      if (!write_error_.empty() && std::chrono::steady_clock::now() - write_error_at_ < std::chrono::seconds(10)) {
        // It reads, but the last write failed: not ready for a WMS that must write missions.
        const json e = json::parse(write_error_, nullptr, false);
        database = "writes failing: " + (e.is_object() && e.contains("detail") && e["detail"].is_string() ? e["detail"].get<std::string>() : write_error_);
        ready = false;
      }
    }
    return ok({{"ready", ready}, {"database", database}, {"vehicles", links}}, ready ? 200 : 503);
  }
  if (path == "/metrics") {
    route = "GET /metrics";
    std::ostringstream out;
    out << "# HELP agvd_http_requests_total HTTP requests by route and status.\n# TYPE agvd_http_requests_total counter\n";
    {
      std::lock_guard lock(metrics_mutex_);
      for (const auto& [k, n] : requests_) {
        const auto sp = k.rfind(' ');
        out << "agvd_http_requests_total{route=\"" << k.substr(0, sp) << "\",status=\"" << k.substr(sp + 1) << "\"} " << n << '\n';
      }
      out << "# HELP agvd_http_request_seconds Time to answer, by route.\n# TYPE agvd_http_request_seconds summary\n";
      for (const auto& [k, l] : latency_) {
        out << "agvd_http_request_seconds_sum{route=\"" << k << "\"} " << l.first << '\n';
        out << "agvd_http_request_seconds_count{route=\"" << k << "\"} " << l.second << '\n';
      }
    }
    out << "# HELP agvd_missions Missions by state.\n# TYPE agvd_missions gauge\n";
    for (const char* s : {"queued", "assigned", "active", "paused", "completed", "failed", "cancelled"}) {
      std::lock_guard lock(*ctx_.db_mutex);
      out << "agvd_missions{state=\"" << s << "\"} " << ctx_.missions->countByState(s) << '\n';
    }
    out << "# HELP agvd_replans_total Re-plans by vehicle.\n# TYPE agvd_replans_total counter\n";
    out << "# HELP agvd_last_replan_seconds The last re-plan's time by vehicle.\n# TYPE agvd_last_replan_seconds gauge\n";
    for (auto* v : ctx_.fleet->vehicles()) {
      const auto s = v->snapshot();
      out << "agvd_replans_total{vehicle=\"" << v->id() << "\"} " << s.replans << '\n';
      out << "agvd_last_replan_seconds{vehicle=\"" << v->id() << "\"} " << s.last_replan_us / 1e6 << '\n';
    }
    if (ctx_.simulation) {
      out << "# HELP agvd_sim_contacts_total Simulation: contacts of a vehicle's footprint with the world, by what.\n"
             "# TYPE agvd_sim_contacts_total counter\n"
             "# HELP agvd_sim_contacts_while_driving_total Simulation: those begun while the wheels turned.\n"
             "# TYPE agvd_sim_contacts_while_driving_total counter\n";
      for (auto* v : ctx_.fleet->vehicles()) {
        const auto s = v->snapshot();
        if (!s.sim) continue;
        for (const auto& [with, n] : {std::pair{"static", s.sim->static_objects}, std::pair{"person", s.sim->people},
                                      std::pair{"vehicle", s.sim->vehicles}}) {
          out << "agvd_sim_contacts_total{vehicle=\"" << v->id() << "\",with=\"" << with << "\"} " << n << '\n';
        }
        out << "agvd_sim_contacts_while_driving_total{vehicle=\"" << v->id() << "\"} " << s.sim->while_driving << '\n';
      }
    }
    out << "# HELP agvd_stream_clients WebSocket clients.\n# TYPE agvd_stream_clients gauge\nagvd_stream_clients "
        << (ctx_.stream ? ctx_.stream->clients() : 0) << '\n';
    out << "# HELP agvd_stream_dropped_frames_total Frames dropped for slow clients.\n"
           "# TYPE agvd_stream_dropped_frames_total counter\nagvd_stream_dropped_frames_total "
        << (ctx_.stream ? ctx_.stream->droppedFrames() : std::uint64_t{0}) << '\n';
    HttpResponse r;
    r.content_type = "text/plain; version=0.0.4";
    r.body = out.str();
    return r;
  }
  if (parts.size() < 2 || parts[0] != "api" || parts[1] != "v1") throw notFound("no such route: " + path);
  const std::vector<std::string> p(parts.begin() + 2, parts.end());
  const auto method = [&](const char* want) {
    if (m != want) throw Problem{405, "Method Not Allowed", "use " + std::string(want) + " on " + path, {}};
  };

  if (p.size() == 1 && p[0] == "session") {
    // Who the key is: what a client (the browser UI) shows and which controls it offers.
    route = "GET /api/v1/session";
    method("GET");
    return ok({{"name", caller.name}, {"role", caller.role}, {"simulation", ctx_.simulation}, {"version", ctx_.version},
               {"mapId", ctx_.map_id}});
  }
  if (p.size() == 1 && p[0] == "openapi.json") {
    route = "GET /api/v1/openapi.json";
    method("GET");
    return ok(openApi(ctx_.version));
  }

  // --- vehicles
  if (!p.empty() && p[0] == "vehicles") {
    if (p.size() == 1) {
      route = "GET /api/v1/vehicles";
      method("GET");
      // The bytes the stream hub serialized this tick (at most 100 ms old), else fresh ones.
      if (const auto items = ctx_.stream ? ctx_.stream->vehiclesItems() : nullptr) {
        HttpResponse r;
        r.body.reserve(items->size() + 10);
        r.body.append("{\"items\":").append(*items).append("}");
        return r;
      }
      json items = json::array();
      for (auto* v : ctx_.fleet->vehicles()) items.push_back(vehicleJson(v->snapshot(), ctx_.fleet->missionOf(v->id()), false));
      return ok({{"items", items}});
    }
    VehicleRuntime* v = ctx_.fleet->vehicle(p[1]);
    if (p.size() == 2) {
      route = "GET /api/v1/vehicles/{id}";
      method("GET");
      if (!v) throw notFound("no vehicle '" + p[1] + "'");
      return ok(vehicleJson(v->snapshot(), ctx_.fleet->missionOf(v->id()), true));
    }
    if (p.size() == 3 && p[2] == "actions") {
      route = "POST /api/v1/vehicles/{id}/actions";
      method("POST");
      need("operator");
      if (!v) throw notFound("no vehicle '" + p[1] + "'");
      const json b = parseBody(req);
      if (!b.contains("action") || !b["action"].is_string()) throw invalid("missing field 'action' (pause, resume, stop, resetError)", "action");
      const std::string action = b["action"].get<std::string>();
      if (action == "resetError") {  // through the vehicle's loop: refused while the board reports a fault
        if (const auto refused = v->resetError()) throw Problem{409, "Conflict", "resetError refused: " + *refused, "action"};
        return ok({{"vehicleId", v->id()}, {"action", action}, {"accepted", true}}, 202);
      }
      const std::string err = ctx_.fleet->vehicleAction(v->id(), action, caller.name);
      if (!err.empty()) throw invalid(err, "action");
      return ok({{"vehicleId", v->id()}, {"action", action}, {"accepted", true}}, 202);
    }
    throw notFound("no such route: " + path);
  }

  // --- missions
  if (!p.empty() && p[0] == "missions") {
    if (p.size() == 1 && m == "POST") {
      route = "POST /api/v1/missions";
      need("operator");
      const json b = parseBody(req);
      // Steps: "goal" {x, y, theta}, or "station", or "steps" [ {x, y, theta} | {station} ].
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
          std::lock_guard lock(*ctx_.db_mutex);
          db::Statement find(*ctx_.db, "SELECT x, y, theta FROM stations WHERE name = ?");
          find.bind(1, std::string_view(name));
          if (!find.step()) throw invalid("no station named '" + name + "'", f + "station");
          st = {find.real(0), find.real(1), find.real(2), name};
        } else {
          st.x = number(s, "x", f);
          st.y = number(s, "y", f);
          st.theta = s.contains("theta") ? number(s, "theta", f) : 0.0;
          std::string why;
          if (!ctx_.fleet->vehicles().empty() && !ctx_.fleet->vehicles().front()->freeOnMap({st.x, st.y, st.theta}, why)) {
            throw invalid("the goal (" + std::to_string(st.x) + ", " + std::to_string(st.y) + ") is " + why, f + "x");
          }
        }
        steps.push_back(st);
      }
      db::Mission mission;
      mission.steps = FleetManager::encodeSteps(steps);
      if (b.contains("vehicleId") && !b["vehicleId"].is_null()) {
        if (!b["vehicleId"].is_string() || !ctx_.fleet->vehicle(b["vehicleId"].get<std::string>())) {
          throw invalid("no vehicle '" + (b["vehicleId"].is_string() ? b["vehicleId"].get<std::string>() : b["vehicleId"].dump()) + "'", "vehicleId");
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
      if (const auto it = req.headers.find("idempotency-key"); it != req.headers.end()) {
        if (it->second.empty() || it->second.size() > 200) throw badRequest("Idempotency-Key must be 1..200 characters", "Idempotency-Key");
        key = caller.name + ":" + it->second;
      }
      std::pair<db::Mission, db::CreateOutcome> created;
      std::vector<db::MissionEvent> events;
      {
        std::lock_guard lock(*ctx_.db_mutex);
        created = ctx_.missions->create(mission, nowMs(), key, sha256Hex(req.body));
        events = ctx_.missions->events(created.first.id);
      }
      if (created.second == db::CreateOutcome::KeyConflict) {
        throw Problem{422, "Unprocessable Entity", "this Idempotency-Key was used for another request (mission " +
                                                        std::to_string(created.first.id) + ")", "Idempotency-Key"};
      }
      HttpResponse r = ok(missionJson(created.first, &events), created.second == db::CreateOutcome::Created ? 201 : 200);
      r.headers.emplace_back("Location", "/api/v1/missions/" + std::to_string(created.first.id));
      if (created.second == db::CreateOutcome::Replayed) r.headers.emplace_back("Idempotent-Replayed", "true");
      return r;
    }
    if (p.size() == 1) {
      route = "GET /api/v1/missions";
      method("GET");
      db::MissionFilter f;
      if (q.count("state") && !q.at("state").empty()) {
        if (!db::isMissionState(q.at("state"))) throw badRequest("unknown state '" + q.at("state") + "'", "state");
        f.state = q.at("state");
      }
      if (q.count("vehicleId") && !q.at("vehicleId").empty()) f.vehicle_id = q.at("vehicleId");
      if (q.count("limit")) {
        const auto n = parseId(q.at("limit"));
        if (!n || *n < 1 || *n > 500) throw badRequest("'limit' must be 1..500", "limit");
        f.limit = static_cast<int>(*n);
      }
      if (q.count("cursor") && !q.at("cursor").empty()) {
        const auto c = parseId(q.at("cursor"));
        if (!c) throw badRequest("'cursor' is not one this API gave out", "cursor");
        f.before_id = *c;
      }
      std::vector<db::Mission> list;
      {
        std::lock_guard lock(*ctx_.db_mutex);
        list = ctx_.missions->list({f.state, f.vehicle_id, f.limit + 1, f.before_id});
      }
      const bool more = static_cast<int>(list.size()) > f.limit;
      if (more) list.pop_back();
      json items = json::array();
      for (const auto& mm : list) items.push_back(missionJson(mm, nullptr));
      return ok({{"items", items}, {"nextCursor", more ? json(std::to_string(list.back().id)) : json(nullptr)}});
    }
    const auto id = parseId(p[1]);
    if (p.size() == 2) {
      route = "GET /api/v1/missions/{id}";
      method("GET");
      if (!id) throw notFound("no mission '" + p[1] + "'");
      std::optional<db::Mission> mm;
      std::vector<db::MissionEvent> events;
      {
        std::lock_guard lock(*ctx_.db_mutex);
        mm = ctx_.missions->get(*id);
        if (mm) events = ctx_.missions->events(*id);
      }
      if (!mm) throw notFound("no mission " + p[1]);
      return ok(missionJson(*mm, &events));
    }
    if (p.size() == 3 && p[2] == "cancel") {
      route = "POST /api/v1/missions/{id}/cancel";
      method("POST");
      need("operator");
      std::optional<db::Mission> mm;
      if (id) {
        std::lock_guard lock(*ctx_.db_mutex);
        mm = ctx_.missions->get(*id);
      }
      if (!mm) throw notFound("no mission " + p[1]);
      if (db::isFinalState(mm->state)) {
        throw Problem{409, "Conflict", "mission " + p[1] + " is " + mm->state + " already", {}};
      }
      ctx_.fleet->cancel(*id, "cancelled by " + caller.name);
      std::vector<db::MissionEvent> events;
      {
        std::lock_guard lock(*ctx_.db_mutex);
        mm = ctx_.missions->get(*id);
        events = ctx_.missions->events(*id);
      }
      return ok(missionJson(*mm, &events));
    }
    throw notFound("no such route: " + path);
  }

  // --- maps and stations
  if (!p.empty() && p[0] == "maps") {
    std::lock_guard lock(*ctx_.db_mutex);
    const auto meta = [&](db::Statement& s) {
      return json{{"id", s.integer(0)},        {"name", s.text(1)},          {"version", s.integer(2)},
                  {"width", s.integer(3)},     {"height", s.integer(4)},     {"resolution", s.real(5)},
                  {"origin", {s.real(6), s.real(7)}}, {"createdAt", iso(s.integer(8))}};
    };
    const char* cols = "SELECT id, name, version, width, height, resolution, origin_x, origin_y, created_at FROM maps";
    if (p.size() == 1 && m == "POST") {
      route = "POST /api/v1/maps";
      need("admin");
      planner::OccupancyGrid grid;
      std::string name = q.count("name") ? q.at("name") : "";
      std::string source;
      const auto ctype = req.headers.count("content-type") ? req.headers.at("content-type") : "";
      try {
        if (ctype.rfind("application/json", 0) == 0) {
          const json b = parseBody(req);
          if (!b.contains("yaml") || !b["yaml"].is_string()) throw invalid("missing field 'yaml' (the map_server YAML text)", "yaml");
          if (!b.contains("pgm") || !b["pgm"].is_string()) throw invalid("missing field 'pgm' (the PGM image, base64)", "pgm");
          if (b.contains("name") && b["name"].is_string()) name = b["name"].get<std::string>();
          std::istringstream yin(b["yaml"].get<std::string>());
          const auto ros = planner::readRosYaml(yin, "yaml");
          const auto image = base64Decode(b["pgm"].get<std::string>());
          if (!image) throw invalid("'pgm' is not base64", "pgm");
          const auto dir = std::filesystem::temp_directory_path() / ("agvd-map-" + newApiKey());
          std::filesystem::create_directories(dir);
          const auto cleanup = [&] { std::filesystem::remove_all(dir); };
          try {
            const std::string image_name = std::filesystem::path(ros.image).filename().string();
            std::ofstream(dir / image_name, std::ios::binary) << *image;
            // The YAML may name the image with a path: it is read from beside the YAML here.
            std::string yaml_text = b["yaml"].get<std::string>();
            std::istringstream lines(yaml_text);
            std::ofstream yaml_out(dir / "map.yaml");
            for (std::string line; std::getline(lines, line);) {
              const auto first = line.find_first_not_of(" \t");
              yaml_out << (first != std::string::npos && line.compare(first, 6, "image:") == 0 ? "image: " + image_name : line) << '\n';
            }
            yaml_out.close();
            grid = planner::loadRosMap(dir / "map.yaml");
          } catch (...) {
            cleanup();
            throw;
          }
          cleanup();
          source = "ROS map_server";
        } else {
          std::istringstream in(req.body);
          double resolution = 0.30;
          if (q.count("resolution")) {
            try {
              resolution = std::stod(q.at("resolution"));
            } catch (const std::exception&) {
              resolution = 0;
            }
            if (!(resolution > 0.005 && resolution <= 5.0)) throw badRequest("'resolution' must be 0.005..5 m", "resolution");
          }
          grid = planner::readMovingAiMap(in, "body", resolution);
          source = "Moving AI";
        }
      } catch (const Problem&) {
        throw;
      } catch (const std::exception& e) {
        throw Problem{422, "Unprocessable Entity", std::string("not a map: ") + e.what(), "body"};
      }
      if (name.empty() || name.size() > 100) throw invalid("give the map a 'name' (query ?name= or the JSON field), 1..100 characters", "name");
      std::int64_t version = 1;
      {
        db::Statement v(*ctx_.db, "SELECT COALESCE(MAX(version), 0) + 1 FROM maps WHERE name = ?");
        v.bind(1, std::string_view(name));
        if (v.step()) version = v.integer(0);
      }
      db::Statement ins(*ctx_.db,
                        "INSERT INTO maps (name, version, width, height, resolution, origin_x, origin_y, grid, source, created_at) "
                        "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
      ins.bind(1, std::string_view(name)).bind(2, version).bind(3, static_cast<std::int64_t>(grid.width()))
          .bind(4, static_cast<std::int64_t>(grid.height())).bind(5, grid.resolution()).bind(6, grid.origin().x)
          .bind(7, grid.origin().y).bindBlob(8, grid.costs()).bind(9, std::string_view(source)).bind(10, nowMs()).run();
      const auto id = ctx_.db->lastInsertId();
      db::Statement s2(*ctx_.db, std::string(cols) + " WHERE id = ?");
      s2.bind(1, id);
      s2.step();
      HttpResponse r = ok(meta(s2), 201);
      r.headers.emplace_back("Location", "/api/v1/maps/" + std::to_string(id));
      return r;
    }
    if (p.size() == 1) {
      route = "GET /api/v1/maps";
      method("GET");
      db::Statement s(*ctx_.db, std::string(cols) + " ORDER BY id");
      json items = json::array();
      while (s.step()) items.push_back(meta(s));
      return ok({{"items", items}});
    }
    const auto id = parseId(p[1]);
    if (p.size() == 2) {
      route = "GET /api/v1/maps/{id}";
      method("GET");
      if (!id) throw notFound("no map '" + p[1] + "'");
      db::Statement s(*ctx_.db, std::string(cols) + " WHERE id = ?");
      s.bind(1, *id);
      if (!s.step()) throw notFound("no map " + p[1]);
      return ok(meta(s));
    }
    if (p.size() == 3 && p[2] == "grid") {
      route = "GET /api/v1/maps/{id}/grid";
      method("GET");
      if (!id) throw notFound("no map '" + p[1] + "'");
      db::Statement s(*ctx_.db, "SELECT width, height, resolution, grid FROM maps WHERE id = ?");
      s.bind(1, *id);
      if (!s.step()) throw notFound("no map " + p[1]);
      const auto grid = s.blob(3);
      HttpResponse r;
      r.content_type = "application/octet-stream";
      r.body.assign(grid.begin(), grid.end());
      r.headers.emplace_back("X-Grid-Width", std::to_string(s.integer(0)));
      r.headers.emplace_back("X-Grid-Height", std::to_string(s.integer(1)));
      r.headers.emplace_back("X-Grid-Resolution", std::to_string(s.real(2)));
      return r;
    }
    throw notFound("no such route: " + path);
  }
  if (!p.empty() && p[0] == "stations") {
    if (p.size() == 1 && m == "GET") {
      route = "GET /api/v1/stations";
      std::lock_guard lock(*ctx_.db_mutex);
      db::Statement s(*ctx_.db, "SELECT name, x, y, theta, map_id FROM stations ORDER BY name");
      json items = json::array();
      while (s.step()) items.push_back({{"name", s.text(0)}, {"pose", {{"x", s.real(1)}, {"y", s.real(2)}, {"theta", s.real(3)}}}, {"mapId", s.integer(4)}});
      return ok({{"items", items}});
    }
    if (p.size() == 1 && m == "POST") {
      route = "POST /api/v1/stations";
      need("operator");
      const json b = parseBody(req);
      if (!b.contains("name") || !b["name"].is_string() || b["name"].get<std::string>().empty() ||
          b["name"].get<std::string>().size() > 100) {
        throw invalid("'name' must be a name of 1..100 characters", "name");
      }
      if (!b.contains("pose") || !b["pose"].is_object()) throw invalid("missing field 'pose' {x, y, theta}", "pose");
      const double x = number(b["pose"], "x", "pose."), y = number(b["pose"], "y", "pose.");
      const double theta = b["pose"].contains("theta") ? number(b["pose"], "theta", "pose.") : 0.0;
      std::string why;
      if (!ctx_.fleet->vehicles().empty() && !ctx_.fleet->vehicles().front()->freeOnMap({x, y, theta}, why)) {
        throw invalid("the pose is " + why, "pose.x");
      }
      const std::string name = b["name"].get<std::string>();
      std::lock_guard lock(*ctx_.db_mutex);
      db::Statement dup(*ctx_.db, "SELECT 1 FROM stations WHERE name = ?");
      dup.bind(1, std::string_view(name));
      if (dup.step()) throw Problem{409, "Conflict", "a station named '" + name + "' exists", "name"};
      db::Statement s(*ctx_.db, "INSERT INTO stations (map_id, name, x, y, theta) VALUES (?, ?, ?, ?, ?)");
      s.bind(1, ctx_.map_id).bind(2, std::string_view(name)).bind(3, x).bind(4, y).bind(5, theta).run();
      return ok({{"name", name}, {"pose", {{"x", x}, {"y", y}, {"theta", theta}}}, {"mapId", ctx_.map_id}}, 201);
    }
    if (p.size() == 2 && m == "DELETE") {
      route = "DELETE /api/v1/stations/{name}";
      need("operator");
      std::lock_guard lock(*ctx_.db_mutex);
      db::Statement s(*ctx_.db, "DELETE FROM stations WHERE name = ?");
      s.bind(1, std::string_view(urlDecode(p[1]))).run();
      if (ctx_.db->changes() == 0) throw notFound("no station '" + urlDecode(p[1]) + "'");
      HttpResponse r;
      r.status = 204;
      return r;
    }
    throw Problem{405, "Method Not Allowed", "use GET or POST on /api/v1/stations, DELETE on /api/v1/stations/{name}", {}};
  }

  // --- keys
  if (!p.empty() && p[0] == "keys") {
    need("admin");
    if (p.size() == 1 && m == "GET") {
      route = "GET /api/v1/keys";
      json items = json::array();
      std::lock_guard lock(*ctx_.db_mutex);
      for (const auto& k : ctx_.keys->list()) {
        items.push_back({{"id", k.id}, {"name", k.name}, {"role", k.role}, {"createdAt", iso(k.created_ms)},
                         {"revokedAt", k.revoked_ms ? json(iso(*k.revoked_ms)) : json(nullptr)}});
      }
      return ok({{"items", items}});
    }
    if (p.size() == 1 && m == "POST") {
      route = "POST /api/v1/keys";
      const json b = parseBody(req);
      if (!b.contains("name") || !b["name"].is_string() || b["name"].get<std::string>().empty()) throw invalid("missing field 'name'", "name");
      if (!b.contains("role") || !b["role"].is_string() || roleRank(b["role"].get<std::string>()) == 0) {
        throw invalid("'role' must be viewer, operator or admin", "role");
      }
      const std::string secret = newApiKey();
      std::lock_guard lock(*ctx_.db_mutex);
      const std::string hash = sha256Hex(secret);
      const auto k = ctx_.keys->add(b["name"].get<std::string>(), b["role"].get<std::string>(), hash, nowMs());
      keys_.add(k.id, k.name, k.role, hash);  // under the database's lock, right after its commit
      return ok({{"id", k.id}, {"name", k.name}, {"role", k.role}, {"key", secret}, {"createdAt", iso(k.created_ms)}}, 201);
    }
    if (p.size() == 2 && m == "DELETE") {
      route = "DELETE /api/v1/keys/{id}";
      const auto id = parseId(p[1]);
      std::lock_guard lock(*ctx_.db_mutex);
      if (!id || !ctx_.keys->revoke(*id, nowMs())) throw notFound("no active key " + p[1]);
      keys_.remove(*id);  // refused from the next request on
      HttpResponse r;
      r.status = 204;
      return r;
    }
    throw Problem{405, "Method Not Allowed", "use GET or POST on /api/v1/keys, DELETE on /api/v1/keys/{id}", {}};
  }

  // --- simulation
  if (p.size() == 2 && p[0] == "sim" && p[1] == "obstacles") {
    route = "POST /api/v1/sim/obstacles";
    method("POST");
    need("operator");
    if (!ctx_.drop_box || !ctx_.add_walker) throw Problem{409, "Conflict", "agvd runs real devices, not a simulation: there is no world to drop obstacles into", {}};
    const json b = parseBody(req);
    const auto onMap = [&](double x, double y, const std::string& field) {
      std::string why;
      if (!ctx_.fleet->vehicles().empty() && !ctx_.fleet->vehicles().front()->freeOnMap({x, y, 0}, why) && why == "outside the map") {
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
      ctx_.add_walker(pts, radius, speed);
      return ok({{"type", "moving"}, {"waypoints", b["waypoints"]}, {"radius", radius}, {"speed", speed}}, 201);
    }
    if (type != "box") throw invalid("'type' must be box or moving", "type");
    const double x = number(b, "x", ""), y = number(b, "y", "");
    const double size = b.contains("size") ? number(b, "size", "") : 0.6;
    if (size <= 0.05 || size > 5.0) throw invalid("'size' must be 0.05..5 m", "size");
    onMap(x, y, "x");
    ctx_.drop_box(x, y, size);
    return ok({{"type", "box"}, {"x", x}, {"y", y}, {"size", size}}, 201);
  }
  if (p.size() == 2 && p[0] == "sim" && p[1] == "faults") {
    route = "POST /api/v1/sim/faults";
    method("POST");
    need("operator");
    if (!ctx_.inject_fault) throw Problem{409, "Conflict", "agvd runs real devices, not a simulation", {}};
    const json b = parseBody(req);
    for (const char* k : {"vehicleId", "device", "fault"}) {
      if (!b.contains(k) || !b[k].is_string()) throw invalid(std::string("missing field '") + k + "'", k);
    }
    const double seconds = b.contains("seconds") ? number(b, "seconds", "") : 3.0;
    if (seconds <= 0 || seconds > 600) throw invalid("'seconds' must be in (0, 600]", "seconds");
    const std::string vid = b["vehicleId"].get<std::string>();
    if (!ctx_.fleet->vehicle(vid)) throw invalid("no vehicle '" + vid + "'", "vehicleId");
    const std::string err = ctx_.inject_fault(vid, b["device"].get<std::string>(), b["fault"].get<std::string>(), seconds);
    if (!err.empty()) throw invalid(err, err.find("device") != std::string::npos ? "device" : "fault");
    return ok({{"vehicleId", vid}, {"device", b["device"]}, {"fault", b["fault"]}, {"seconds", seconds}}, 202);
  }
  throw notFound("no such route: " + path);
}

}  // namespace agv::server
