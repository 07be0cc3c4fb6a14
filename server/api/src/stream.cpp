// The stream resource: GET /api/v1/stream upgraded to a WebSocket. Who may open it and with
// which topics; the frames themselves are the stream hub's (server/core).
#include <nlohmann/json.hpp>

#include "agv/server/api.hpp"
#include "agv/server/stream.hpp"
#include "problem.hpp"

namespace agv::server {

std::shared_ptr<StreamSubscriber> Api::openStream(const HttpRequest& request, HttpResponse& refusal) {
  if (ctx_.stream == nullptr) {
    refusal = problemJson(503, "Service Unavailable", "this server has no stream");
    return nullptr;
  }
  // Browsers cannot set headers on a WebSocket: the key may come as ?key=KEY too.
  const auto query = parseQuery(request.target);
  HttpRequest auth = request;
  if (const auto key = query.find("key"); key != query.end() && !auth.headers.count("authorization")) {
    auth.headers["authorization"] = "Bearer " + key->second;
  }
  const Caller caller = authenticate(auth);
  if (caller.retry_after.count() > 0) {
    refusal = problemJson(429, "Too Many Requests", "too many failed authentications; try again later", "Authorization");
    refusal.headers.emplace_back("Retry-After", std::to_string((caller.retry_after.count() + 999) / 1000));
    return nullptr;
  }
  if (caller.role.empty()) {
    refusal = problemJson(401, "Unauthorized", "send an API key: Authorization: Bearer KEY or ?key=KEY");
    return nullptr;
  }
  auto subscriber = ctx_.stream->subscribe();
  if (const auto topics = query.find("topics"); topics != query.end() && !topics->second.empty()) {
    json list = json::array();
    std::size_t start = 0;
    while (true) {
      const auto comma = topics->second.find(',', start);
      list.push_back(topics->second.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    if (ctx_.stream->onClientMessage(*subscriber, json{{"subscribe", list}}.dump())) {
      ctx_.stream->unsubscribe(subscriber);
      refusal = problemJson(400, "Bad Request", "unknown topic in ?topics= (vehicles, paths, grid, scans, missions, events)", "topics");
      return nullptr;
    }
  }
  return subscriber;
}

}  // namespace agv::server
