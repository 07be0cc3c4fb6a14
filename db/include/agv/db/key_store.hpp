#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "agv/db/database.hpp"

namespace agv::db {

/// An API key as stored: only the hash of the secret is kept.
struct ApiKey {
  std::int64_t id = 0;
  std::string name;
  std::string role;  ///< viewer, operator, admin
  std::string key_hash;
  std::int64_t created_ms = 0;
  std::optional<std::int64_t> revoked_ms;
};

/// API keys in the database. Thread-safe: every call holds the database's lock throughout.
class KeyStore {
 public:
  explicit KeyStore(Database& db) : db_(db) {}
  ApiKey add(const std::string& name, const std::string& role, const std::string& key_hash, std::int64_t now_ms);
  /// The key with this hash, if it exists and is not revoked.
  std::optional<ApiKey> findActive(const std::string& key_hash);
  std::vector<ApiKey> list();
  /// false if there is no such key or it was revoked already.
  bool revoke(std::int64_t id, std::int64_t now_ms);
  std::int64_t countActiveAdmins();

 private:
  Database& db_;
};

}  // namespace agv::db
