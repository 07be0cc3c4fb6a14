#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "agv/db/database.hpp"
#include "agv/db/key_store.hpp"
#include "agv/db/map_store.hpp"
#include "agv/db/mission_store.hpp"
#include "agv/db/station_store.hpp"
#include "agv/server/auth.hpp"
#include "agv/server/fleet.hpp"
#include "agv/server/sim_control.hpp"
#include "agv/server/stream.hpp"

namespace agv::server {

/// An HTTP request as the API sees it (the transport is elsewhere): header names lowercase.
struct HttpRequest {
  std::string method;
  std::string target;  ///< path and query
  std::map<std::string, std::string> headers;
  std::string body;
  std::string remote_address;  ///< the peer's IP address (rate limits), empty when unknown
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

/// An application/problem+json answer (RFC 9457): type, title, status, detail and, when given,
/// the request field that was wrong.
HttpResponse problemJson(int status, const std::string& title, const std::string& detail, const std::string& field = {});

/// What the API serves from. The stores are thread-safe (the database's own lock): the API holds
/// no mutex of its own around them.
/// What activating a map came to (POST /api/v1/maps/{id}/activate).
struct MapActivation {
  std::optional<std::string> refused;  ///< 409: why not now (missions running, vehicles that cannot take it)
  /// Stations and vehicles whose place the new map blocks: (what, why). Refused (422) unless
  /// forced; with force, activated all the same and listed.
  std::vector<std::pair<std::string, std::string>> blocked;
};

struct ApiContext {
  db::Database* db = nullptr;
  db::MissionStore* missions = nullptr;
  db::KeyStore* keys = nullptr;
  db::MapStore* maps = nullptr;
  db::StationStore* stations = nullptr;
  FleetManager* fleet = nullptr;
  std::int64_t map_id = 0;          ///< the site's map in the database (the active one unless active_map_id says)
  /// The map the vehicles drive now, and the switch to another (agvd sets both; without, maps
  /// cannot be activated).
  std::function<std::int64_t()> active_map_id;
  std::function<MapActivation(const db::MapRecord& map, bool force)> activate_map;
  std::int64_t activeMapId() const { return active_map_id ? active_map_id() : map_id; }
  bool simulation = false;
  std::string version = "0.1.0";
  /// The simulated site (obstacles dropped into the world, device faults); nullptr without --sim.
  SimControl* sim = nullptr;
  StreamHub* stream = nullptr;
  /// More of /metrics (Prometheus text, HELP and TYPE lines included), e.g. the VDA 5050 master's.
  std::function<std::string()> extra_metrics;
  /// Where the API reports what it could not do (a database that refused a write, a 500):
  /// `level` is "error" or "warning".
  std::function<void(const std::string& level, const std::string& line)> log;
};

struct ApiState;

/// REST API v1 (JSON, camelCase), /healthz, /readyz, /metrics. Every route but /healthz needs a
/// key (Authorization: Bearer KEY); writes need operator, keys admin. Errors are
/// application/problem+json naming the field that was wrong; none of them changes any state.
/// One route table (server/api/src/router.hpp) drives dispatch, OpenAPI and the metrics labels.
/// Thread-safe.
class Api {
 public:
  explicit Api(ApiContext context);
  ~Api();
  Api(const Api&) = delete;
  Api& operator=(const Api&) = delete;
  HttpResponse handle(const HttpRequest& request);
  /// Every route the API answers, "METHOD /path/{param}" (the OpenAPI test checks them).
  static std::vector<std::string> routes();
  /// The key of the caller, checked in memory (no SQL): empty role when missing or wrong, and
  /// `retry_after` set when the caller's address is refused for too many failures (429).
  struct Caller {
    std::string name;
    std::string role;
    std::chrono::milliseconds retry_after{0};
  };
  Caller authenticate(const HttpRequest& request);
  /// False for the requests answered from memory alone (health, vehicles, session, OpenAPI):
  /// the network layer runs those on its I/O threads and the rest on its workers.
  static bool touchesDatabase(const HttpRequest& request);
  /// GET /api/v1/stream: a subscriber for a client allowed to open the stream, with the topics of
  /// ?topics=a,b subscribed (the key in the Authorization header or ?key=KEY, as browsers cannot
  /// set headers on a WebSocket); nullptr and `refusal` (401, 429 with Retry-After, 400 for an
  /// unknown topic: problem+json) otherwise.
  std::shared_ptr<StreamSubscriber> openStream(const HttpRequest& request, HttpResponse& refusal);

 private:
  HttpResponse dispatch(const HttpRequest& request, std::string& route);
  ApiContext ctx_;
  std::unique_ptr<ApiState> state_;
};

}  // namespace agv::server
