#include "agv/db/database.hpp"

#include <sqlite3.h>

#include <array>

namespace agv::db {

namespace {

/// The schema, one migration per entry; never edit a released one, append a new one.
constexpr std::array<const char*, 2> kMigrations = {
    // 1: maps, stations, vehicles, missions with their events, API keys, idempotency keys.
    R"sql(
CREATE TABLE maps (
  id          INTEGER PRIMARY KEY,
  name        TEXT NOT NULL,
  version     INTEGER NOT NULL,
  width       INTEGER NOT NULL CHECK (width > 0),
  height      INTEGER NOT NULL CHECK (height > 0),
  resolution  REAL NOT NULL CHECK (resolution > 0),
  origin_x    REAL NOT NULL DEFAULT 0,
  origin_y    REAL NOT NULL DEFAULT 0,
  grid        BLOB NOT NULL,
  source      TEXT,
  created_at  INTEGER NOT NULL,
  UNIQUE (name, version)
);
CREATE TABLE stations (
  id      INTEGER PRIMARY KEY,
  map_id  INTEGER NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  name    TEXT NOT NULL UNIQUE,
  x       REAL NOT NULL,
  y       REAL NOT NULL,
  theta   REAL NOT NULL
);
CREATE TABLE vehicles (
  id      TEXT PRIMARY KEY,
  config  TEXT NOT NULL
);
CREATE TABLE missions (
  id              INTEGER PRIMARY KEY,
  state           TEXT NOT NULL CHECK (state IN ('queued','assigned','active','paused','completed','failed','cancelled')),
  vehicle_id      TEXT,
  requested_vehicle TEXT,
  priority        INTEGER NOT NULL DEFAULT 0,
  deadline        INTEGER,
  steps           TEXT NOT NULL,
  current_step    INTEGER NOT NULL DEFAULT 0,
  failure_reason  TEXT,
  created_at      INTEGER NOT NULL,
  updated_at      INTEGER NOT NULL
);
CREATE INDEX missions_state ON missions(state, id);
CREATE INDEX missions_vehicle ON missions(vehicle_id, id);
CREATE TABLE mission_events (
  id          INTEGER PRIMARY KEY,
  mission_id  INTEGER NOT NULL REFERENCES missions(id) ON DELETE CASCADE,
  time        INTEGER NOT NULL,
  state       TEXT NOT NULL,
  reason      TEXT NOT NULL
);
CREATE INDEX mission_events_mission ON mission_events(mission_id, id);
CREATE TABLE api_keys (
  id          INTEGER PRIMARY KEY,
  name        TEXT NOT NULL,
  role        TEXT NOT NULL CHECK (role IN ('viewer','operator','admin')),
  key_hash    TEXT NOT NULL UNIQUE,
  created_at  INTEGER NOT NULL,
  revoked_at  INTEGER
);
CREATE TABLE idempotency_keys (
  key           TEXT PRIMARY KEY,
  request_hash  TEXT NOT NULL,
  mission_id    INTEGER NOT NULL REFERENCES missions(id) ON DELETE CASCADE,
  created_at    INTEGER NOT NULL
);
)sql",
    // 2: settings, the site-wide choices that survive a restart (the active map, ...).
    R"sql(
CREATE TABLE settings (
  key         TEXT PRIMARY KEY,
  value       TEXT NOT NULL,
  updated_at  INTEGER NOT NULL
);
)sql",
};

}  // namespace

Statement::Statement(Database& db, std::string_view sql) : db_(db) {
  if (sqlite3_prepare_v2(db.handle(), sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr) != SQLITE_OK) {
    db.fail("cannot prepare '" + std::string(sql.substr(0, 60)) + "'");
  }
}

Statement::~Statement() { sqlite3_finalize(stmt_); }

Statement& Statement::bind(int i, std::int64_t v) {
  if (sqlite3_bind_int64(stmt_, i, v) != SQLITE_OK) db_.fail("bind");
  return *this;
}
Statement& Statement::bind(int i, double v) {
  if (sqlite3_bind_double(stmt_, i, v) != SQLITE_OK) db_.fail("bind");
  return *this;
}
Statement& Statement::bind(int i, std::string_view v) {
  if (sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT) != SQLITE_OK) db_.fail("bind");
  return *this;
}
Statement& Statement::bindBlob(int i, const std::vector<std::uint8_t>& v) {
  if (sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT) != SQLITE_OK) db_.fail("bind");
  return *this;
}
Statement& Statement::bindNull(int i) {
  if (sqlite3_bind_null(stmt_, i) != SQLITE_OK) db_.fail("bind");
  return *this;
}
Statement& Statement::bind(int i, const std::optional<std::string>& v) { return v ? bind(i, std::string_view(*v)) : bindNull(i); }

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  db_.fail("step");
}

void Statement::run() {
  while (step()) {
  }
}

void Statement::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

std::int64_t Statement::integer(int c) const { return sqlite3_column_int64(stmt_, c); }
double Statement::real(int c) const { return sqlite3_column_double(stmt_, c); }
bool Statement::isNull(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
std::string Statement::text(int c) const {
  const auto* p = sqlite3_column_text(stmt_, c);
  return p ? std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(stmt_, c))) : std::string();
}
std::optional<std::string> Statement::optionalText(int c) const {
  if (isNull(c)) return std::nullopt;
  return text(c);
}
std::vector<std::uint8_t> Statement::blob(int c) const {
  const auto* p = static_cast<const std::uint8_t*>(sqlite3_column_blob(stmt_, c));
  const int n = sqlite3_column_bytes(stmt_, c);
  return p ? std::vector<std::uint8_t>(p, p + n) : std::vector<std::uint8_t>{};
}

Database::Database(const std::filesystem::path& file) : file_(file) {
  if (sqlite3_open_v2(file.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
    const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw DbError(file.string() + ": cannot open: " + why);
  }
  sqlite3_busy_timeout(db_, 5000);
  try {
    // Reading the schema first tells a file that is not a database apart ("file is not a database").
    exec("PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON;");
    migrate();
  } catch (...) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

Database::~Database() { sqlite3_close(db_); }

void Database::fail(std::string_view what) const {
  throw DbError(file_.string() + ": " + std::string(what) + ": " + sqlite3_errmsg(db_));
}

void Database::exec(std::string_view sql) {
  const auto held = lock();
  char* error = nullptr;
  if (sqlite3_exec(db_, std::string(sql).c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    const std::string why = error ? error : "unknown error";
    sqlite3_free(error);
    throw DbError(file_.string() + ": " + why);
  }
}

int Database::schemaVersion() {
  const auto held = lock();
  Statement s(*this, "PRAGMA user_version");
  return s.step() ? static_cast<int>(s.integer(0)) : 0;
}

int Database::latestSchemaVersion() { return static_cast<int>(kMigrations.size()); }

std::optional<std::string> Database::setting(std::string_view key) {
  const auto held = lock();
  Statement s(*this, "SELECT value FROM settings WHERE key = ?");
  s.bind(1, key);
  return s.step() ? std::optional(s.text(0)) : std::nullopt;
}

void Database::setSetting(std::string_view key, std::string_view value, std::int64_t now_ms) {
  const auto held = lock();
  Statement s(*this, "INSERT INTO settings (key, value, updated_at) VALUES (?, ?, ?) "
                     "ON CONFLICT (key) DO UPDATE SET value = excluded.value, updated_at = excluded.updated_at");
  s.bind(1, key).bind(2, value).bind(3, now_ms);
  s.run();
}

std::int64_t Database::lastInsertId() const { return sqlite3_last_insert_rowid(db_); }
int Database::changes() const { return sqlite3_changes(db_); }

void Database::migrate() {
  const int have = schemaVersion();
  if (have > latestSchemaVersion()) {
    throw DbError(file_.string() + ": schema version " + std::to_string(have) + " is newer than this agvd knows (" +
                  std::to_string(latestSchemaVersion()) + ")");
  }
  for (int v = have; v < latestSchemaVersion(); ++v) {
    Transaction t(*this);
    exec(kMigrations[static_cast<std::size_t>(v)]);
    exec("PRAGMA user_version = " + std::to_string(v + 1));
    t.commit();
  }
}

Database::Transaction::Transaction(Database& db) : db_(db), lock_(db.lock()) { db_.exec("BEGIN IMMEDIATE"); }

Database::Transaction::~Transaction() {
  if (!done_) {
    char* error = nullptr;
    sqlite3_exec(db_.handle(), "ROLLBACK", nullptr, nullptr, &error);
    sqlite3_free(error);
  }
}

void Database::Transaction::commit() {
  db_.exec("COMMIT");
  done_ = true;
}

}  // namespace agv::db
