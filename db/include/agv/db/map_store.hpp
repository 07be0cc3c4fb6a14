#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "agv/db/database.hpp"
#include "agv/db/station_store.hpp"

namespace agv::db {

/// One version of a named map (table maps). The grid is one cost byte per cell, row-major,
/// width * height bytes; it is read only where asked for (else empty).
struct MapRecord {
  std::int64_t id = 0;
  std::string name;
  std::int64_t version = 0;  ///< 1, 2, ... per name
  std::int64_t width = 0;    ///< cells
  std::int64_t height = 0;
  double resolution = 0;     ///< m per cell
  double origin_x = 0;       ///< m
  double origin_y = 0;
  std::string source;        ///< where it came from ("Moving AI", "ROS map_server", "site file"); empty if none
  std::int64_t created_ms = 0;
  std::vector<std::uint8_t> grid;
};

/// The maps in the database. Thread-safe: every call holds the database's lock throughout.
class MapStore {
 public:
  explicit MapStore(Database& db) : db_(db) {}

  /// Every version of every map without grids, ordered by id (oldest first).
  std::vector<MapRecord> list();
  std::optional<MapRecord> get(std::int64_t id, bool with_grid = false);
  /// The newest version of the map with this name.
  std::optional<MapRecord> latestByName(std::string_view name, bool with_grid = false);
  /// The version add() would give the next map of this name (1 for a new name).
  std::int64_t nextVersion(std::string_view name);
  /// Stores a new version of `name` (the next one) in one transaction; returns it as stored,
  /// without the grid. A grid that is not width * height bytes, or a width, height or resolution
  /// not above 0, is a DbError.
  MapRecord add(std::string_view name, std::int64_t width, std::int64_t height, double resolution, double origin_x,
                double origin_y, const std::vector<std::uint8_t>& grid, std::string_view source, std::int64_t now_ms);
  /// The site file's map: in one transaction, stores the map as version 1 (source "site file")
  /// unless a map of this name exists, and adds the stations whose names are not taken yet, on
  /// the newest version of the map (their map_id is ignored). Returns that map's id. Calling it
  /// again, in this process or after a restart, changes nothing.
  std::int64_t ensureSiteMap(std::string_view name, std::int64_t width, std::int64_t height, double resolution,
                             double origin_x, double origin_y, const std::vector<std::uint8_t>& grid,
                             const std::vector<Station>& stations, std::int64_t now_ms);

 private:
  std::int64_t insert(std::string_view name, std::int64_t version, std::int64_t width, std::int64_t height,
                      double resolution, double origin_x, double origin_y, const std::vector<std::uint8_t>& grid,
                      std::string_view source, std::int64_t now_ms);
  Database& db_;
};

}  // namespace agv::db
