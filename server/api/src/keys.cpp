// API keys (admin): list without secrets, create (the secret shown once), revoke. The key ring in
// memory changes with the database, under its lock, so that the two never disagree.
#include <nlohmann/json.hpp>

#include "agv/server/auth.hpp"
#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {
namespace {

HttpResponse list(Call& c) {
  json items = json::array();
  for (const auto& k : c.ctx.keys->list()) {
    items.push_back({{"id", k.id},
                     {"name", k.name},
                     {"role", k.role},
                     {"createdAt", iso(k.created_ms)},
                     {"revokedAt", k.revoked_ms ? json(iso(*k.revoked_ms)) : json(nullptr)}});
  }
  return ok({{"items", items}});
}

HttpResponse create(Call& c) {
  const json b = parseBody(c.request);
  if (!b.contains("name") || !b["name"].is_string() || b["name"].get<std::string>().empty()) throw invalid("missing field 'name'", "name");
  if (!b.contains("role") || !b["role"].is_string() || roleRank(b["role"].get<std::string>()) == 0) {
    throw invalid("'role' must be viewer, operator or admin", "role");
  }
  const std::string secret = newApiKey();
  const std::string hash = sha256Hex(secret);
  const auto lock = c.ctx.db->lock();
  const auto k = c.ctx.keys->add(b["name"].get<std::string>(), b["role"].get<std::string>(), hash, nowMs());
  c.state.keys.add(k.id, k.name, k.role, hash);  // right after its commit, before a revoke can run
  return ok({{"id", k.id}, {"name", k.name}, {"role", k.role}, {"key", secret}, {"createdAt", iso(k.created_ms)}}, 201);
}

HttpResponse revoke(Call& c) {
  const std::string& raw = c.param("id");
  const auto id = parseId(raw);
  const auto lock = c.ctx.db->lock();
  if (!id || !c.ctx.keys->revoke(*id, nowMs())) throw notFound("no active key " + raw);
  c.state.keys.remove(*id);  // refused from the next request on
  return noContent();
}

}  // namespace

void addKeyRoutes(RouteTable& t) {
  t.add("GET", "/api/v1/keys", Access::Admin, "API keys (admin; never the secrets)", list);
  t.add("POST", "/api/v1/keys", Access::Admin, "a new API key (admin; the secret is shown once)", create);
  t.add("DELETE", "/api/v1/keys/{id}", Access::Admin, "revoke an API key (admin)", revoke);
}

}  // namespace agv::server
