#include "agv/db/map_store.hpp"

namespace agv::db {

namespace {

constexpr const char* kColumns = "id, name, version, width, height, resolution, origin_x, origin_y, source, created_at";

/// The columns above, and the grid as column 10 where selected.
MapRecord read(const Statement& s, bool with_grid) {
  MapRecord m;
  m.id = s.integer(0);
  m.name = s.text(1);
  m.version = s.integer(2);
  m.width = s.integer(3);
  m.height = s.integer(4);
  m.resolution = s.real(5);
  m.origin_x = s.real(6);
  m.origin_y = s.real(7);
  m.source = s.text(8);  // NULL reads as ""
  m.created_ms = s.integer(9);
  if (with_grid) m.grid = s.blob(10);
  return m;
}

std::string select(bool with_grid) { return std::string("SELECT ") + kColumns + (with_grid ? ", grid" : "") + " FROM maps"; }

}  // namespace

std::vector<MapRecord> MapStore::list() {
  const auto held = db_.lock();
  Statement s(db_, select(false) + " ORDER BY id");
  std::vector<MapRecord> out;
  while (s.step()) out.push_back(read(s, false));
  return out;
}

std::optional<MapRecord> MapStore::get(std::int64_t id, bool with_grid) {
  const auto held = db_.lock();
  Statement s(db_, select(with_grid) + " WHERE id = ?");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return read(s, with_grid);
}

std::optional<MapRecord> MapStore::latestByName(std::string_view name, bool with_grid) {
  const auto held = db_.lock();
  Statement s(db_, select(with_grid) + " WHERE name = ? ORDER BY version DESC LIMIT 1");
  s.bind(1, name);
  if (!s.step()) return std::nullopt;
  return read(s, with_grid);
}

std::int64_t MapStore::nextVersion(std::string_view name) {
  const auto held = db_.lock();
  Statement s(db_, "SELECT COALESCE(MAX(version), 0) + 1 FROM maps WHERE name = ?");
  s.bind(1, name);
  return s.step() ? s.integer(0) : 1;
}

std::int64_t MapStore::insert(std::string_view name, std::int64_t version, std::int64_t width, std::int64_t height,
                              double resolution, double origin_x, double origin_y, const std::vector<std::uint8_t>& grid,
                              std::string_view source, std::int64_t now_ms) {
  if (width <= 0 || height <= 0 || !(resolution > 0)) {
    throw DbError("map '" + std::string(name) + "': width, height and resolution must be above 0");
  }
  if (static_cast<std::uint64_t>(width) * static_cast<std::uint64_t>(height) != grid.size()) {
    throw DbError("map '" + std::string(name) + "': the grid has " + std::to_string(grid.size()) + " cells, not " +
                  std::to_string(width) + " x " + std::to_string(height));
  }
  Statement s(db_,
              "INSERT INTO maps (name, version, width, height, resolution, origin_x, origin_y, grid, source, created_at) "
              "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
  s.bind(1, name).bind(2, version).bind(3, width).bind(4, height).bind(5, resolution).bind(6, origin_x).bind(7, origin_y)
      .bindBlob(8, grid).bind(9, source).bind(10, now_ms).run();
  return db_.lastInsertId();
}

MapRecord MapStore::add(std::string_view name, std::int64_t width, std::int64_t height, double resolution, double origin_x,
                        double origin_y, const std::vector<std::uint8_t>& grid, std::string_view source, std::int64_t now_ms) {
  Database::Transaction t(db_);  // holds the lock
  const std::int64_t version = nextVersion(name);
  const std::int64_t id = insert(name, version, width, height, resolution, origin_x, origin_y, grid, source, now_ms);
  t.commit();
  return {id, std::string(name), version, width, height, resolution, origin_x, origin_y, std::string(source), now_ms, {}};
}

std::int64_t MapStore::ensureSiteMap(std::string_view name, std::int64_t width, std::int64_t height, double resolution,
                                     double origin_x, double origin_y, const std::vector<std::uint8_t>& grid,
                                     const std::vector<Station>& stations, std::int64_t now_ms) {
  Database::Transaction t(db_);  // holds the lock: the look-up and the inserts are one unit
  const auto existing = latestByName(name);
  const std::int64_t map_id =
      existing ? existing->id : insert(name, 1, width, height, resolution, origin_x, origin_y, grid, "site file", now_ms);
  Statement s(db_, "INSERT INTO stations (map_id, name, x, y, theta) VALUES (?, ?, ?, ?, ?) ON CONFLICT (name) DO NOTHING");
  for (const auto& st : stations) {
    s.reset();
    s.bind(1, map_id).bind(2, std::string_view(st.name)).bind(3, st.x).bind(4, st.y).bind(5, st.theta).run();
  }
  t.commit();
  return map_id;
}

}  // namespace agv::db
