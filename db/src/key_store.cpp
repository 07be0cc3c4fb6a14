#include "agv/db/key_store.hpp"

namespace agv::db {

namespace {

ApiKey read(const Statement& s) {
  ApiKey k;
  k.id = s.integer(0);
  k.name = s.text(1);
  k.role = s.text(2);
  k.key_hash = s.text(3);
  k.created_ms = s.integer(4);
  if (!s.isNull(5)) k.revoked_ms = s.integer(5);
  return k;
}

constexpr const char* kColumns = "id, name, role, key_hash, created_at, revoked_at";

}  // namespace

ApiKey KeyStore::add(const std::string& name, const std::string& role, const std::string& key_hash, std::int64_t now_ms) {
  const auto held = db_.lock();
  if (role != "viewer" && role != "operator" && role != "admin") throw DbError("unknown role '" + role + "'");
  Statement s(db_, "INSERT INTO api_keys (name, role, key_hash, created_at) VALUES (?, ?, ?, ?)");
  s.bind(1, std::string_view(name)).bind(2, std::string_view(role)).bind(3, std::string_view(key_hash)).bind(4, now_ms).run();
  return {db_.lastInsertId(), name, role, key_hash, now_ms, std::nullopt};
}

std::optional<ApiKey> KeyStore::findActive(const std::string& key_hash) {
  const auto held = db_.lock();
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM api_keys WHERE key_hash = ? AND revoked_at IS NULL");
  s.bind(1, std::string_view(key_hash));
  if (!s.step()) return std::nullopt;
  return read(s);
}

std::vector<ApiKey> KeyStore::list() {
  const auto held = db_.lock();
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM api_keys ORDER BY id");
  std::vector<ApiKey> out;
  while (s.step()) out.push_back(read(s));
  return out;
}

bool KeyStore::revoke(std::int64_t id, std::int64_t now_ms) {
  const auto held = db_.lock();
  Statement s(db_, "UPDATE api_keys SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL");
  s.bind(1, now_ms).bind(2, id).run();
  return db_.changes() > 0;
}

std::int64_t KeyStore::countActiveAdmins() {
  const auto held = db_.lock();
  Statement s(db_, "SELECT COUNT(*) FROM api_keys WHERE role = 'admin' AND revoked_at IS NULL");
  return s.step() ? s.integer(0) : 0;
}

}  // namespace agv::db
