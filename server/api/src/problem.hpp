#pragma once

// problem+json and the request helpers every resource uses: body parsing, number fields, the
// query string, ids. Private to agv_server_api.
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "agv/server/api.hpp"
#include "agv/server/fleet.hpp"
#include "agv/server/json_codec.hpp"

namespace agv::server {

/// A client error, thrown by a handler and answered as application/problem+json by the router.
/// Nothing was changed by the request that ends in one.
struct Problem {
  int status;
  std::string title;
  std::string detail;
  std::string field;
};

HttpResponse problem(const Problem& p);
Problem badRequest(const std::string& detail, const std::string& field = {});
Problem invalid(const std::string& detail, const std::string& field);  ///< 422
Problem notFound(const std::string& detail);
Problem conflict(const std::string& detail, const std::string& field = {});  ///< 409

/// A JSON answer (application/json).
HttpResponse ok(const json& body, int status = 200);
/// 204, no body.
HttpResponse noContent();

/// The request's body as a JSON object; a 400 Problem when it is empty, not JSON or not an object.
json parseBody(const HttpRequest& request);
/// `j[key]` as a finite number; a 422 Problem naming `where + key` when missing or not one.
double number(const json& j, const std::string& key, const std::string& where);
std::string urlDecode(const std::string& s);
/// The query string's parameters, decoded; the last of a repeated name wins.
std::map<std::string, std::string> parseQuery(const std::string& target);
/// A non-negative decimal id of at most 18 digits; nullopt for anything else.
std::optional<std::int64_t> parseId(const std::string& s);
/// Standard base64 (line breaks ignored); nullopt when it is not.
std::optional<std::string> base64Decode(const std::string& in);

/// Whether a vehicle may not stand at `p` on the site map; `why` says why ("outside the map",
/// "inside an obstacle", "too close to an obstacle for the vehicle").
inline bool blockedOnSite(const ApiContext& ctx, const planner::Pose2& p, std::string& why) {
  const auto blocked = ctx.fleet->siteMap().blocked(p);
  if (blocked) why = *blocked;
  return blocked.has_value();
}

}  // namespace agv::server
