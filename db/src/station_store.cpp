#include "agv/db/station_store.hpp"

namespace agv::db {

namespace {

constexpr const char* kColumns = "name, x, y, theta, map_id";

Station read(const Statement& s) { return {s.text(0), s.real(1), s.real(2), s.real(3), s.integer(4)}; }

}  // namespace

std::vector<Station> StationStore::list() {
  const auto held = db_.lock();
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM stations ORDER BY name");
  std::vector<Station> out;
  while (s.step()) out.push_back(read(s));
  return out;
}

std::optional<Station> StationStore::find(std::string_view name) {
  const auto held = db_.lock();
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM stations WHERE name = ?");
  s.bind(1, name);
  if (!s.step()) return std::nullopt;
  return read(s);
}

bool StationStore::add(const Station& st) {
  const auto held = db_.lock();
  // Only the name's uniqueness is let pass as "exists"; any other failure (the map) throws.
  Statement s(db_, "INSERT INTO stations (map_id, name, x, y, theta) VALUES (?, ?, ?, ?, ?) ON CONFLICT (name) DO NOTHING");
  s.bind(1, st.map_id).bind(2, std::string_view(st.name)).bind(3, st.x).bind(4, st.y).bind(5, st.theta).run();
  return db_.changes() > 0;
}

bool StationStore::remove(std::string_view name) {
  const auto held = db_.lock();
  Statement s(db_, "DELETE FROM stations WHERE name = ?");
  s.bind(1, name).run();
  return db_.changes() > 0;
}

}  // namespace agv::db
