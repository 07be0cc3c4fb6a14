#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "agv/db/database.hpp"

namespace agv::db {

/// A named pose on a map (table stations); names are unique site-wide.
struct Station {
  std::string name;
  double x = 0;
  double y = 0;
  double theta = 0;
  std::int64_t map_id = 0;
};

/// The stations in the database. Thread-safe: every call holds the database's lock throughout.
class StationStore {
 public:
  explicit StationStore(Database& db) : db_(db) {}

  /// Ordered by name.
  std::vector<Station> list();
  std::optional<Station> find(std::string_view name);
  /// Stores the station; false (and nothing stored) if a station of that name exists. A map_id
  /// that names no map is a DbError (foreign key).
  bool add(const Station& station);
  /// Whether a station of that name was there (and is now removed).
  bool remove(std::string_view name);

 private:
  Database& db_;
};

}  // namespace agv::db
