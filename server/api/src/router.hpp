#pragma once

// The route table: one entry per route (method, path pattern, role, summary, handler). It drives
// dispatch (Api::handle), the OpenAPI document, the metrics labels and Api::routes(). Private to
// agv_server_api.
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "agv/server/api.hpp"
#include "agv/server/auth.hpp"

namespace agv::server {

/// Who may call a route: no key at all, or a key of at least this role.
enum class Access { Public, Viewer, Operator, Admin };
/// "viewer", "operator", "admin"; "" for Public.
std::string_view roleName(Access access);

/// The API's own state that routes read and change: the key ring (changed with the database on
/// create and revoke), the authentication throttle, the request metrics and the last failed write.
struct ApiState {
  KeyRing keys;
  AuthThrottle throttle;
  std::mutex metrics_mutex;  ///< guards the members below
  /// The last write the database refused (a full disk, a read-only file system) and when:
  /// /readyz answers 503 with it for 10 s after each one, or until a write succeeds.
  std::string write_error;
  std::chrono::steady_clock::time_point write_error_at{};
  std::map<std::string, std::uint64_t> requests;                   ///< "route status" -> count
  std::map<std::string, std::pair<double, std::uint64_t>> latency;  ///< route -> (sum s, count)
};

class RouteTable;

/// One request as a handler sees it: the caller is authenticated and has the route's role.
struct Call {
  const HttpRequest& request;
  const Api::Caller& caller;
  ApiContext& ctx;
  ApiState& state;
  const RouteTable& table;
  std::string path;                           ///< without the query
  std::map<std::string, std::string> query;   ///< decoded
  std::map<std::string, std::string> params;  ///< the pattern's {names}, as sent (not decoded)
  const std::string& param(const std::string& name) const { return params.at(name); }
};

using Handler = std::function<HttpResponse(Call&)>;

struct Route {
  std::string method;       ///< GET, POST, DELETE
  std::string path;         ///< pattern: "/api/v1/missions/{id}"
  Access access = Access::Viewer;
  std::string summary;      ///< OpenAPI
  Handler handler;
  /// Answered from memory alone (the fleet's snapshots, the key ring): the network layer may run
  /// it on its I/O threads (Api::touchesDatabase).
  bool from_memory = false;
  std::vector<std::string> segments;  ///< the pattern split at '/'
  /// The metrics label and the Api::routes() entry: "METHOD /path/{param}".
  std::string label() const { return method + " " + path; }
};

/// The routes in the order added (the OpenAPI document keeps it). Not thread-safe to add to;
/// const use is.
class RouteTable {
 public:
  Route& add(std::string method, std::string path, Access access, std::string summary, Handler handler);

  struct Match {
    const Route* route = nullptr;             ///< the route of this method and path, if any
    std::vector<const Route*> at_path;        ///< every route whose pattern matches the path
    std::map<std::string, std::string> params;
    /// The methods at the path ("GET, POST"), for a 405's Allow header.
    std::string allow() const;
  };
  /// Matches segment by segment: a literal segment equals, a {param} takes any one segment.
  /// Empty segments are ignored ("/api/v1//missions/" is "/api/v1/missions").
  Match match(const std::string& method, const std::string& path) const;
  const std::vector<Route>& routes() const { return routes_; }

 private:
  std::vector<Route> routes_;
};

std::vector<std::string> splitPath(const std::string& path);

/// The API's table, built once (thread-safe).
const RouteTable& apiRoutes();

}  // namespace agv::server
