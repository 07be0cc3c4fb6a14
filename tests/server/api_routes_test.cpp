// The REST API through its route table, without sockets: an Api over a real SQLite file in a
// temporary folder with the real stores and a fleet without vehicles, called with
// Api::handle(HttpRequest{...}). Auth, roles per route, bad input as problem+json naming the field,
// 404/405, state unchanged after a refused request, OpenAPI and the metrics labels from the table.
#include <catch2/catch.hpp>

#include <atomic>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <unistd.h>

#include "agv/db/database.hpp"
#include "agv/db/key_store.hpp"
#include "agv/db/map_store.hpp"
#include "agv/db/mission_store.hpp"
#include "agv/db/station_store.hpp"
#include "agv/server/api.hpp"
#include "agv/server/auth.hpp"
#include "agv/server/fleet.hpp"
#include "agv/server/site_map.hpp"
#include "agv/server/stream.hpp"

namespace fs = std::filesystem;
using agv::server::Api;
using agv::server::HttpRequest;
using agv::server::HttpResponse;
using Json = nlohmann::json;

namespace {

fs::path freshDir() {
  static std::atomic<int> n{0};
  const fs::path d = fs::temp_directory_path() / ("agv-api-test-" + std::to_string(::getpid()) + "-" + std::to_string(n++));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

struct Secrets {
  std::string admin = "agv_admin_secret_for_tests";
  std::string op = "agv_operator_secret_for_tests";
  std::string viewer = "agv_viewer_secret_for_tests";
};

Secrets seed(agv::db::KeyStore& keys) {
  Secrets s;
  keys.add("root", "admin", agv::server::sha256Hex(s.admin), 1000);
  keys.add("wms", "operator", agv::server::sha256Hex(s.op), 1000);
  keys.add("screen", "viewer", agv::server::sha256Hex(s.viewer), 1000);
  return s;
}

std::int64_t siteMap(agv::db::MapStore& maps) {
  return maps.ensureSiteMap("site", 4, 3, 0.5, 0.0, 0.0, std::vector<std::uint8_t>(12, 0),
                            {{"A", 0.5, 0.5, 0.0, 0}, {"B", 1.5, 0.5, 1.57, 0}}, 1000);
}

/// One API over its own database file (removed at the end).
struct Fixture {
  fs::path dir = freshDir();
  agv::db::Database db{dir / "agvd.db"};
  agv::db::MissionStore missions{db};
  agv::db::KeyStore keys{db};
  agv::db::MapStore maps{db};
  agv::db::StationStore stations{db};
  Secrets secret = seed(keys);
  std::int64_t map_id = siteMap(maps);
  /// 10 m x 6 m, open: goals and stations inside are free, outside are refused.
  agv::server::SiteMap site{agv::planner::OccupancyGrid(20, 12, 0.5)};
  agv::server::FleetManager fleet{missions, site, {}, [] { return std::int64_t{1'800'000'000'000}; }};
  Api api{context()};

  ~Fixture() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }

  agv::server::ApiContext context() {
    agv::server::ApiContext c;
    c.db = &db;
    c.missions = &missions;
    c.keys = &keys;
    c.maps = &maps;
    c.stations = &stations;
    c.fleet = &fleet;
    c.map_id = map_id;
    return c;
  }

  HttpResponse call(const std::string& method, const std::string& target, const std::string& key = {}, const std::string& body = {},
                    std::map<std::string, std::string> headers = {}) {
    HttpRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.remote_address = "10.0.0.1";
    r.headers = std::move(headers);
    if (!key.empty()) r.headers["authorization"] = "Bearer " + key;
    if (!body.empty() && !r.headers.count("content-type")) r.headers["content-type"] = "application/json";
    return api.handle(r);
  }
};

Json body(const HttpResponse& r) { return Json::parse(r.body); }

/// A problem+json answer of this status naming this field ("" for none).
void isProblem(const HttpResponse& r, int status, const std::string& field) {
  INFO(r.status << " " << r.body);
  REQUIRE(r.status == status);
  CHECK(r.content_type == "application/problem+json");
  const Json j = body(r);
  CHECK(j["type"] == "about:blank");
  CHECK(j["status"] == status);
  CHECK(j["title"].is_string());
  CHECK(j["detail"].is_string());
  if (field.empty()) {
    CHECK_FALSE(j.contains("field"));
  } else {
    CHECK(j["field"] == field);
  }
}

std::string header(const HttpResponse& r, const std::string& name) {
  for (const auto& [k, v] : r.headers) {
    if (k == name) return v;
  }
  return {};
}

/// The role each route needs; every route in the table must be here (a new one is tested too).
const std::map<std::string, std::string> kRoles = {
    {"GET /healthz", ""},
    {"GET /readyz", "viewer"},
    {"GET /metrics", "viewer"},
    {"GET /api/v1/openapi.json", "viewer"},
    {"GET /api/v1/session", "viewer"},
    {"GET /api/v1/vehicles", "viewer"},
    {"GET /api/v1/vehicles/{id}", "viewer"},
    {"POST /api/v1/vehicles/{id}/actions", "operator"},
    {"POST /api/v1/missions", "operator"},
    {"GET /api/v1/missions", "viewer"},
    {"GET /api/v1/missions/{id}", "viewer"},
    {"POST /api/v1/missions/{id}/cancel", "operator"},
    {"GET /api/v1/maps", "viewer"},
    {"POST /api/v1/maps", "admin"},
    {"POST /api/v1/maps/{id}/activate", "admin"},
    {"GET /api/v1/maps/{id}", "viewer"},
    {"GET /api/v1/maps/{id}/grid", "viewer"},
    {"GET /api/v1/stations", "viewer"},
    {"POST /api/v1/stations", "operator"},
    {"DELETE /api/v1/stations/{name}", "operator"},
    {"GET /api/v1/keys", "admin"},
    {"POST /api/v1/keys", "admin"},
    {"DELETE /api/v1/keys/{id}", "admin"},
    {"POST /api/v1/sim/obstacles", "operator"},
    {"POST /api/v1/sim/faults", "operator"},
};

std::string concrete(const std::string& pattern) {
  std::string out = pattern;
  if (out == "/api/v1/keys/{id}") return "/api/v1/keys/999";  // not the admin's own key
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"{id}", "1"}, {"{name}", "A"}}) {
    if (const auto at = out.find(from); at != std::string::npos) out.replace(at, from.size(), to);
  }
  return out;
}

}  // namespace

TEST_CASE("api: a key is needed everywhere but /healthz, 401 says why, 429 after many failures", "[api][auth]") {
  Fixture f;
  CHECK(f.call("GET", "/healthz").status == 200);
  CHECK(body(f.call("GET", "/healthz"))["status"] == "ok");

  auto r = f.call("GET", "/api/v1/missions");
  isProblem(r, 401, "Authorization");
  CHECK(header(r, "WWW-Authenticate") == "Bearer");
  CHECK(body(r)["detail"].get<std::string>().find("send an API key") != std::string::npos);
  r = f.call("GET", "/api/v1/missions", "agv_wrong");
  isProblem(r, 401, "Authorization");
  CHECK(body(r)["detail"].get<std::string>().find("not valid") != std::string::npos);
  // An unknown route without a key says nothing about what exists.
  isProblem(f.call("GET", "/api/v1/nothing"), 401, "Authorization");

  for (int i = 0; i < 25; ++i) f.call("GET", "/api/v1/session", "agv_guess_" + std::to_string(i));
  r = f.call("GET", "/api/v1/session", f.secret.admin);
  isProblem(r, 429, "Authorization");
  CHECK(std::stoi(header(r, "Retry-After")) >= 1);
  CHECK(f.call("GET", "/healthz").status == 200);  // the open route is not throttled
}

TEST_CASE("api: every route refuses a key below its role with 403, and only below it", "[api][auth]") {
  Fixture f;
  const std::map<std::string, std::string> key_of = {{"viewer", f.secret.viewer}, {"operator", f.secret.op}, {"admin", f.secret.admin}};
  const std::map<std::string, int> rank = {{"", 0}, {"viewer", 1}, {"operator", 2}, {"admin", 3}};
  for (const std::string& label : Api::routes()) {
    INFO(label);
    REQUIRE(kRoles.count(label) == 1);
    const auto sp = label.find(' ');
    const std::string method = label.substr(0, sp), path = concrete(label.substr(sp + 1));
    const std::string& needs = kRoles.at(label);
    for (const auto& [role, key] : key_of) {
      INFO(role);
      const HttpResponse r = f.call(method, path, key, method == "POST" ? "{}" : "");
      if (rank.at(role) < rank.at(needs)) {
        isProblem(r, 403, "");
        CHECK(body(r)["detail"].get<std::string>().find("needs the " + needs + " role") != std::string::npos);
      } else {
        CHECK(r.status != 403);
        CHECK(r.status != 401);
        CHECK(r.status < 500);
      }
    }
  }
  CHECK(kRoles.size() == Api::routes().size());
}

TEST_CASE("api: no route is 404, another method 405 with Allow", "[api][router]") {
  Fixture f;
  auto r = f.call("GET", "/api/v1/nothing", f.secret.viewer);
  isProblem(r, 404, "");
  CHECK(body(r)["detail"] == "no such route: /api/v1/nothing");
  isProblem(f.call("GET", "/api/v1/missions/1/2/3", f.secret.viewer), 404, "");
  isProblem(f.call("GET", "/elsewhere", f.secret.viewer), 404, "");

  r = f.call("PUT", "/api/v1/stations", f.secret.admin, "{}");
  isProblem(r, 405, "");
  CHECK(header(r, "Allow") == "GET, POST");
  r = f.call("GET", "/api/v1/missions/1/cancel", f.secret.admin);
  isProblem(r, 405, "");
  CHECK(header(r, "Allow") == "POST");
  r = f.call("POST", "/healthz");  // no key needed to be told
  isProblem(r, 405, "");
  CHECK(header(r, "Allow") == "GET");
  // Path parameters and empty segments.
  CHECK(f.call("GET", "/api/v1//missions/", f.secret.viewer).status == 200);
  isProblem(f.call("GET", "/api/v1/missions/abc", f.secret.viewer), 404, "");
}

TEST_CASE("api: missions: bad input is 400/422 naming the field, and stores nothing", "[api][missions]") {
  Fixture f;
  const auto count = [&] { return body(f.call("GET", "/api/v1/missions", f.secret.viewer))["items"].size(); };
  REQUIRE(count() == 0);
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op), 400, "");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, "{not json"), 400, "");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, "[1]"), 400, "");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, "{}"), 422, "goal");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"goal": {"y": 1}})"), 422, "goal.x");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"goal": {"x": "1", "y": 1}})"), 422, "goal.x");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"steps": []})"), 422, "steps");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"steps": [{"x": 1, "y": 1}, 7]})"), 422, "steps[1]");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"steps": [{"station": "nowhere"}]})"), 422, "steps[0].station");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": 5})"), 422, "station");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "A", "vehicleId": "agv-9"})"), 422, "vehicleId");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "A", "priority": 1.5})"), 422, "priority");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "A", "priority": 5000})"), 422, "priority");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "A", "deadline": "soon"})"), 422, "deadline");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"goal": {"x": 50, "y": 1}})"), 422, "goal.x");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"steps": [{"x": 1, "y": 1}, {"x": -3, "y": 1}]})"), 422,
            "steps[1].x");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.viewer, R"({"station": "A"})"), 403, "");
  CHECK(count() == 0);
  CHECK(f.missions.list({}).empty());

  isProblem(f.call("GET", "/api/v1/missions?state=bogus", f.secret.viewer), 400, "state");
  isProblem(f.call("GET", "/api/v1/missions?limit=0", f.secret.viewer), 400, "limit");
  isProblem(f.call("GET", "/api/v1/missions?limit=501", f.secret.viewer), 400, "limit");
  isProblem(f.call("GET", "/api/v1/missions?cursor=x", f.secret.viewer), 400, "cursor");
  isProblem(f.call("GET", "/api/v1/missions/99", f.secret.viewer), 404, "");
  isProblem(f.call("POST", "/api/v1/missions/99/cancel", f.secret.op), 404, "");
}

TEST_CASE("api: missions: create, replay by Idempotency-Key, list, get, cancel", "[api][missions]") {
  Fixture f;
  auto r = f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "B", "priority": 3})", {{"idempotency-key", "k1"}});
  REQUIRE(r.status == 201);
  const Json m = body(r);
  const auto id = m["id"].get<std::int64_t>();
  CHECK(header(r, "Location") == "/api/v1/missions/" + std::to_string(id));
  CHECK(m["state"] == "queued");
  CHECK(m["priority"] == 3);

  r = f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "B", "priority": 3})", {{"idempotency-key", "k1"}});
  CHECK(r.status == 200);
  CHECK(header(r, "Idempotent-Replayed") == "true");
  CHECK(body(r)["id"] == id);
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "A"})", {{"idempotency-key", "k1"}}), 422, "Idempotency-Key");
  isProblem(f.call("POST", "/api/v1/missions", f.secret.op, R"({"station": "A"})", {{"idempotency-key", ""}}), 400, "Idempotency-Key");

  REQUIRE(f.call("POST", "/api/v1/missions", f.secret.op, R"({"goal": {"x": 1.0, "y": 0.5}})").status == 201);
  const Json list = body(f.call("GET", "/api/v1/missions?limit=1", f.secret.viewer));
  REQUIRE(list["items"].size() == 1);
  CHECK(list["nextCursor"] == std::to_string(list["items"][0]["id"].get<std::int64_t>()));
  const Json rest = body(f.call("GET", "/api/v1/missions?cursor=" + list["nextCursor"].get<std::string>(), f.secret.viewer));
  REQUIRE(rest["items"].size() == 1);
  CHECK(rest["items"][0]["id"] == id);
  CHECK(rest["nextCursor"].is_null());
  CHECK(body(f.call("GET", "/api/v1/missions?state=queued", f.secret.viewer))["items"].size() == 2);

  const Json one = body(f.call("GET", "/api/v1/missions/" + std::to_string(id), f.secret.viewer));
  CHECK(one["id"] == id);
  CHECK(one.contains("events"));

  r = f.call("POST", "/api/v1/missions/" + std::to_string(id) + "/cancel", f.secret.op);
  REQUIRE(r.status == 200);
  CHECK(body(r)["state"] == "cancelled");
  isProblem(f.call("POST", "/api/v1/missions/" + std::to_string(id) + "/cancel", f.secret.op), 409, "");
  CHECK(f.missions.get(id)->state == "cancelled");
}

TEST_CASE("api: stations: list, add, refuse a duplicate or bad pose unchanged, remove", "[api][stations]") {
  Fixture f;
  const auto names = [&] {
    std::set<std::string> out;
    const Json list = body(f.call("GET", "/api/v1/stations", f.secret.viewer));
    for (const auto& s : list["items"]) out.insert(s["name"].get<std::string>());
    return out;
  };
  REQUIRE(names() == std::set<std::string>{"A", "B"});
  const Json first = body(f.call("GET", "/api/v1/stations", f.secret.viewer))["items"][0];
  CHECK(first["pose"]["x"] == 0.5);
  CHECK(first["mapId"] == f.map_id);

  auto r = f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "C", "pose": {"x": 1.0, "y": 1.0}})");
  REQUIRE(r.status == 201);
  CHECK(body(r)["pose"]["theta"] == 0.0);
  CHECK(names() == std::set<std::string>{"A", "B", "C"});

  isProblem(f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "C", "pose": {"x": 1.0, "y": 1.0}})"), 409, "name");
  isProblem(f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "", "pose": {"x": 1.0, "y": 1.0}})"), 422, "name");
  isProblem(f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "D"})"), 422, "pose");
  isProblem(f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "D", "pose": {"x": 1.0}})"), 422, "pose.y");
  isProblem(f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "D", "pose": {"x": 1, "y": 1, "theta": "n"}})"), 422,
            "pose.theta");
  isProblem(f.call("POST", "/api/v1/stations", f.secret.op, R"({"name": "D", "pose": {"x": 40, "y": 1}})"), 422, "pose.x");
  isProblem(f.call("DELETE", "/api/v1/stations/C", f.secret.viewer), 403, "");
  CHECK(names() == std::set<std::string>{"A", "B", "C"});

  CHECK(f.call("DELETE", "/api/v1/stations/C", f.secret.op).status == 204);
  isProblem(f.call("DELETE", "/api/v1/stations/C", f.secret.op), 404, "");
  CHECK(names() == std::set<std::string>{"A", "B"});
  CHECK(f.stations.list().size() == 2);
}

TEST_CASE("api: maps: list, import a Moving AI map as a new version, metadata and grid, bad maps refused", "[api][maps]") {
  Fixture f;
  auto r = f.call("GET", "/api/v1/maps", f.secret.viewer);
  REQUIRE(r.status == 200);
  REQUIRE(body(r)["items"].size() == 1);
  CHECK(body(r)["items"][0]["name"] == "site");

  const std::string text = "type octile\nheight 2\nwidth 3\nmap\n.@.\n...\n";
  const std::map<std::string, std::string> plain = {{"content-type", "text/plain"}};
  isProblem(f.call("POST", "/api/v1/maps?name=hall", f.secret.op, text, plain), 403, "");
  isProblem(f.call("POST", "/api/v1/maps?name=hall", f.secret.admin, "not a map", plain), 422, "body");
  isProblem(f.call("POST", "/api/v1/maps", f.secret.admin, text, plain), 422, "name");
  isProblem(f.call("POST", "/api/v1/maps?name=hall&resolution=0", f.secret.admin, text, plain), 400, "resolution");
  isProblem(f.call("POST", "/api/v1/maps", f.secret.admin, R"({"name": "ros"})"), 422, "yaml");
  isProblem(f.call("POST", "/api/v1/maps", f.secret.admin,
                   R"({"name": "ros", "yaml": "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "pgm": "***"})"),
            422, "pgm");
  CHECK(f.maps.list().size() == 1);

  r = f.call("POST", "/api/v1/maps?name=hall&resolution=0.25", f.secret.admin, text, plain);
  REQUIRE(r.status == 201);
  const Json m = body(r);
  CHECK(m["name"] == "hall");
  CHECK(m["version"] == 1);
  CHECK(m["width"] == 3);
  CHECK(m["height"] == 2);
  CHECK(m["resolution"] == 0.25);
  CHECK(m["origin"].is_array());
  const std::string id = std::to_string(m["id"].get<std::int64_t>());
  CHECK(header(r, "Location") == "/api/v1/maps/" + id);
  CHECK(body(f.call("POST", "/api/v1/maps?name=hall", f.secret.admin, text, plain))["version"] == 2);

  CHECK(body(f.call("GET", "/api/v1/maps/" + id, f.secret.viewer)) == m);
  r = f.call("GET", "/api/v1/maps/" + id + "/grid", f.secret.viewer);
  REQUIRE(r.status == 200);
  CHECK(r.content_type == "application/octet-stream");
  CHECK(r.body.size() == 6);
  CHECK(header(r, "X-Grid-Width") == "3");
  CHECK(header(r, "X-Grid-Height") == "2");
  CHECK(std::stod(header(r, "X-Grid-Resolution")) == Approx(0.25));
  isProblem(f.call("GET", "/api/v1/maps/999", f.secret.viewer), 404, "");
  isProblem(f.call("GET", "/api/v1/maps/x/grid", f.secret.viewer), 404, "");
}

TEST_CASE("api: keys: create (secret once), it authenticates, revoke, it is refused", "[api][keys]") {
  Fixture f;
  isProblem(f.call("GET", "/api/v1/keys", f.secret.op), 403, "");
  const auto n = body(f.call("GET", "/api/v1/keys", f.secret.admin))["items"].size();
  CHECK(n == 3);
  const Json keys = body(f.call("GET", "/api/v1/keys", f.secret.admin));
  for (const auto& k : keys["items"]) CHECK_FALSE(k.contains("key"));
  isProblem(f.call("POST", "/api/v1/keys", f.secret.admin, R"({"role": "viewer"})"), 422, "name");
  isProblem(f.call("POST", "/api/v1/keys", f.secret.admin, R"({"name": "x", "role": "king"})"), 422, "role");
  CHECK(body(f.call("GET", "/api/v1/keys", f.secret.admin))["items"].size() == n);

  auto r = f.call("POST", "/api/v1/keys", f.secret.admin, R"({"name": "belt", "role": "operator"})");
  REQUIRE(r.status == 201);
  const std::string key = body(r)["key"];
  const std::string id = std::to_string(body(r)["id"].get<std::int64_t>());
  const Json who = body(f.call("GET", "/api/v1/session", key));
  CHECK(who["name"] == "belt");
  CHECK(who["role"] == "operator");
  CHECK(who["mapId"] == f.map_id);
  CHECK(who["simulation"] == false);

  CHECK(f.call("DELETE", "/api/v1/keys/" + id, f.secret.admin).status == 204);
  isProblem(f.call("GET", "/api/v1/session", key), 401, "Authorization");
  isProblem(f.call("DELETE", "/api/v1/keys/" + id, f.secret.admin), 404, "");
  isProblem(f.call("DELETE", "/api/v1/keys/nope", f.secret.admin), 404, "");
}

TEST_CASE("api: vehicles and sim routes without vehicles or a world: 404, 422, 409", "[api][vehicles][sim]") {
  Fixture f;
  auto r = f.call("GET", "/api/v1/vehicles", f.secret.viewer);
  REQUIRE(r.status == 200);
  CHECK(body(r)["items"].empty());
  isProblem(f.call("GET", "/api/v1/vehicles/agv-1", f.secret.viewer), 404, "");
  isProblem(f.call("POST", "/api/v1/vehicles/agv-1/actions", f.secret.op, R"({"action": "pause"})"), 404, "");
  isProblem(f.call("POST", "/api/v1/sim/obstacles", f.secret.op, R"({"x": 1, "y": 1})"), 409, "");
  isProblem(f.call("POST", "/api/v1/sim/faults", f.secret.op, R"({"vehicleId": "agv-1"})"), 409, "");
}

TEST_CASE("api: readyz and metrics, the metrics count each request under its route's label", "[api][system]") {
  Fixture f;
  auto r = f.call("GET", "/readyz", f.secret.viewer);
  REQUIRE(r.status == 200);
  CHECK(body(r)["ready"] == true);
  CHECK(body(r)["database"] == "ok");

  f.call("GET", "/api/v1/missions/77", f.secret.viewer);
  f.call("GET", "/api/v1/stations", f.secret.viewer);
  f.call("GET", "/api/v1/stations");
  f.call("GET", "/api/v1/nothing", f.secret.viewer);
  r = f.call("GET", "/metrics", f.secret.viewer);
  REQUIRE(r.status == 200);
  CHECK(r.content_type.rfind("text/plain", 0) == 0);
  CHECK(r.body.find("agvd_http_requests_total{route=\"GET /api/v1/missions/{id}\",status=\"404\"} 1") != std::string::npos);
  CHECK(r.body.find("agvd_http_requests_total{route=\"GET /api/v1/stations\",status=\"200\"} 1") != std::string::npos);
  CHECK(r.body.find("agvd_http_requests_total{route=\"auth\",status=\"401\"} 1") != std::string::npos);
  CHECK(r.body.find("agvd_http_requests_total{route=\"unmatched\",status=\"404\"} 1") != std::string::npos);
  CHECK(r.body.find("agvd_http_request_seconds_count{route=\"GET /readyz\"} 1") != std::string::npos);
  CHECK(r.body.find("agvd_missions{state=\"queued\"} 0") != std::string::npos);
  CHECK(r.body.find("agvd_stream_clients 0") != std::string::npos);
}

TEST_CASE("api: the OpenAPI document is the route table, and so is Api::routes()", "[api][openapi]") {
  Fixture f;
  const auto r = f.call("GET", "/api/v1/openapi.json", f.secret.viewer);
  REQUIRE(r.status == 200);
  const Json doc = body(r);
  CHECK(doc["openapi"] == "3.0.3");
  std::set<std::string> documented;
  for (const auto& [path, ops] : doc["paths"].items()) {
    for (const auto& [method, op] : ops.items()) {
      std::string m = method;
      for (auto& ch : m) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
      documented.insert(m + " " + path);
      CHECK(op["summary"].is_string());
      CHECK(op.contains("security") == (path != "/healthz"));
    }
  }
  const auto routes = Api::routes();
  CHECK(documented == std::set<std::string>(routes.begin(), routes.end()));
  CHECK(routes.size() == documented.size());
}

TEST_CASE("api: what is answered from memory is said by the table", "[api][router]") {
  const auto req = [](const std::string& method, const std::string& target) {
    HttpRequest r;
    r.method = method;
    r.target = target;
    return r;
  };
  CHECK_FALSE(Api::touchesDatabase(req("GET", "/healthz")));
  CHECK_FALSE(Api::touchesDatabase(req("GET", "/api/v1/vehicles")));
  CHECK_FALSE(Api::touchesDatabase(req("GET", "/api/v1/vehicles/agv-1")));
  CHECK_FALSE(Api::touchesDatabase(req("GET", "/api/v1/session?x=1")));
  CHECK_FALSE(Api::touchesDatabase(req("GET", "/api/v1/openapi.json")));
  CHECK(Api::touchesDatabase(req("POST", "/api/v1/vehicles/agv-1/actions")));
  CHECK(Api::touchesDatabase(req("GET", "/api/v1/missions")));
  CHECK(Api::touchesDatabase(req("GET", "/metrics")));
  CHECK(Api::touchesDatabase(req("GET", "/readyz")));
  CHECK(Api::touchesDatabase(req("GET", "/api/v1/nothing")));
}

TEST_CASE("api: stream: opened with a key in the header or ?key=, topics from ?topics=, refused in problem+json", "[api][stream]") {
  Fixture f;
  agv::server::StreamHub hub(f.fleet, f.missions, f.map_id);
  agv::server::ApiContext c = f.context();
  c.stream = &hub;
  Api api(c);
  const auto open = [&](const std::string& target, const std::string& bearer, HttpResponse& refusal) {
    HttpRequest r;
    r.method = "GET";
    r.target = target;
    r.remote_address = "10.0.0.2";
    if (!bearer.empty()) r.headers["authorization"] = "Bearer " + bearer;
    return api.openStream(r, refusal);
  };
  HttpResponse refusal;
  CHECK_FALSE(open("/api/v1/stream", "", refusal));
  isProblem(refusal, 401, "");
  CHECK(body(refusal)["detail"].get<std::string>().find("?key=KEY") != std::string::npos);
  refusal = {};
  CHECK_FALSE(open("/api/v1/stream?key=wrong", "", refusal));
  isProblem(refusal, 401, "");
  CHECK(hub.clients() == 0);

  refusal = {};
  auto s = open("/api/v1/stream?key=" + f.secret.viewer + "&topics=missions,events", "", refusal);
  REQUIRE(s);
  CHECK(s->wants("missions"));
  CHECK(s->wants("events"));
  CHECK_FALSE(s->wants("scans"));
  CHECK(hub.clients() == 1);
  hub.unsubscribe(s);

  refusal = {};
  CHECK_FALSE(open("/api/v1/stream?topics=missions,bogus", f.secret.op, refusal));
  isProblem(refusal, 400, "topics");
  CHECK(hub.clients() == 0);  // the refused one is not left subscribed

  refusal = {};
  auto header_only = open("/api/v1/stream", f.secret.op, refusal);
  REQUIRE(header_only);
  CHECK(header_only->wants("vehicles") == false);  // nothing until it subscribes
  hub.unsubscribe(header_only);
}
