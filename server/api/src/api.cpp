#include "agv/server/api.hpp"

#include <nlohmann/json.hpp>
#include <string>
#include <utility>

#include "problem.hpp"
#include "router.hpp"

namespace agv::server {

Api::Api(ApiContext context) : ctx_(std::move(context)), state_(std::make_unique<ApiState>()) {
  if (ctx_.keys) {
    for (const auto& k : ctx_.keys->list()) {
      if (!k.revoked_ms) state_->keys.add(k.id, k.name, k.role, k.key_hash);
    }
  }
}

Api::~Api() = default;

std::vector<std::string> Api::routes() {
  std::vector<std::string> out;
  for (const auto& r : apiRoutes().routes()) out.push_back(r.label());
  return out;
}

bool Api::touchesDatabase(const HttpRequest& req) {
  const auto m = apiRoutes().match(req.method, req.target.substr(0, req.target.find('?')));
  return !(m.route && m.route->from_memory);
}

Api::Caller Api::authenticate(const HttpRequest& req) {
  Caller c;
  if (const auto wait = state_->throttle.refusedFor(req.remote_address); wait.count() > 0) {
    c.retry_after = wait;
    return c;
  }
  const auto it = req.headers.find("authorization");
  if (it == req.headers.end()) return c;
  const std::string& h = it->second;
  const auto k = h.size() > 7 && h.compare(0, 7, "Bearer ") == 0 ? state_->keys.find(h.substr(7)) : std::nullopt;
  if (!k) {
    state_->throttle.failed(req.remote_address);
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
  std::lock_guard lock(state_->metrics_mutex);
  if (req.method != "GET" && req.method != "HEAD") {
    if (r.status == 503 && route != "unmatched") {
      state_->write_error = r.body.size() > 300 ? r.body.substr(0, 300) : r.body;
      state_->write_error_at = std::chrono::steady_clock::now();
    } else if (r.status < 400) {
      state_->write_error.clear();
    }
  }
  ++state_->requests[route + " " + std::to_string(r.status)];
  auto& l = state_->latency[route];
  l.first += s;
  ++l.second;
  return r;
}

// The router: match the table, authenticate unless every route at the path is public (401, 429),
// 404 for no route, 405 with Allow for another method, 403 below the route's role, then the
// route's handler. `route` is the metrics label: the route's "METHOD /path/{param}", "auth" for
// a refused key, "unmatched" for no route.
HttpResponse Api::dispatch(const HttpRequest& req, std::string& route) {
  const std::string path = req.target.substr(0, req.target.find('?'));
  const RouteTable& table = apiRoutes();
  auto m = table.match(req.method, path);

  bool open = !m.at_path.empty();
  for (const Route* r : m.at_path) open = open && r->access == Access::Public;
  Caller caller;
  if (!open) {
    caller = authenticate(req);
    if (caller.retry_after.count() > 0) {
      route = "auth";
      const std::string seconds = std::to_string((caller.retry_after.count() + 999) / 1000);
      HttpResponse r = problem({429, "Too Many Requests",
                                "too many failed authentications from " + req.remote_address + "; try again in " + seconds + " s",
                                "Authorization"});
      r.headers.emplace_back("Retry-After", seconds);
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
  }
  if (m.at_path.empty()) throw notFound("no such route: " + path);
  if (!m.route) {
    route = m.at_path.front()->label();
    std::string methods;
    for (const Route* r : m.at_path) {
      if (methods.find(r->method) != std::string::npos) continue;
      methods += (methods.empty() ? "" : " or ") + r->method;
    }
    HttpResponse r = problem({405, "Method Not Allowed", "use " + methods + " on " + path, {}});
    r.headers.emplace_back("Allow", m.allow());
    return r;
  }
  const Route& entry = *m.route;
  route = entry.label();
  if (entry.access != Access::Public) {
    const std::string role(roleName(entry.access));
    if (roleRank(caller.role) < roleRank(role)) {
      throw Problem{403, "Forbidden", "this needs the " + role + " role; the key '" + caller.name + "' is " + caller.role, {}};
    }
  }
  Call call{req, caller, ctx_, *state_, table, path, parseQuery(req.target), std::move(m.params)};
  return entry.handler(call);
}

}  // namespace agv::server
