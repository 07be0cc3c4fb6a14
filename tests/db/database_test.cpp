// db/: a real SQLite file in a temporary directory; every test opens its own.
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>
#include <sys/wait.h>
#include <unistd.h>

#include <sqlite3.h>

#include <algorithm>

#include "agv/db/database.hpp"
#include "agv/db/key_store.hpp"
#include "agv/db/map_store.hpp"
#include "agv/db/mission_store.hpp"
#include "agv/db/station_store.hpp"

using namespace agv::db;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    char tmpl[] = "/tmp/agv-db-test-XXXXXX";
    path = ::mkdtemp(tmpl);
  }
  ~TempDir() { fs::remove_all(path); }
};

std::string stepsOf(int i) {
  std::string s = "[";  // (built in steps: GCC 12 warns falsely about "[" + to_string(i) + "]")
  s += std::to_string(i);
  s += ']';
  return s;
}

Mission mission(const std::string& steps, std::int64_t priority = 0) {
  Mission m;
  m.steps = steps;
  m.priority = priority;
  return m;
}

}  // namespace

TEST_CASE("a new database is created with the latest schema, WAL journal and foreign keys") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  CHECK(db.schemaVersion() == Database::latestSchemaVersion());
  Statement j(db, "PRAGMA journal_mode");
  REQUIRE(j.step());
  CHECK(j.text(0) == "wal");
  Statement f(db, "PRAGMA foreign_keys");
  REQUIRE(f.step());
  CHECK(f.integer(0) == 1);
  Statement s(db, "PRAGMA synchronous");
  REQUIRE(s.step());
  CHECK(s.integer(0) == 2);  // FULL
  // An event must belong to a mission.
  CHECK_THROWS_AS(db.exec("INSERT INTO mission_events (mission_id, time, state, reason) VALUES (99, 0, 'queued', 'x')"), DbError);
}

TEST_CASE("opening again keeps the data and does not migrate twice") {
  TempDir dir;
  std::int64_t id = 0;
  {
    Database db(dir.path / "agvd.db");
    MissionStore store(db);
    id = store.create(mission(R"([{"station":"dock"}])"), 1000).first.id;
  }
  Database db(dir.path / "agvd.db");
  CHECK(db.schemaVersion() == Database::latestSchemaVersion());
  MissionStore store(db);
  const auto m = store.get(id);
  REQUIRE(m);
  CHECK(m->steps == R"([{"station":"dock"}])");
  CHECK(m->state == "queued");
}

TEST_CASE("a file that is not a database, or from a newer agvd, is refused with its name") {
  TempDir dir;
  {
    std::ofstream(dir.path / "junk.db") << "this is not an SQLite database, just some text that is long enough";
  }
  try {
    Database db(dir.path / "junk.db");
    FAIL("opened a text file");
  } catch (const DbError& e) {
    CHECK(std::string(e.what()).find("junk.db") != std::string::npos);
  }
  {
    Database db(dir.path / "new.db");
    db.exec("PRAGMA user_version = 99");
  }
  CHECK_THROWS_WITH(Database(dir.path / "new.db"), Catch::Contains("schema version 99 is newer"));
  CHECK_THROWS_AS(Database(dir.path / "no/such/dir/x.db"), DbError);
}

TEST_CASE("missions: created queued with an event, listed newest first in pages, filtered") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MissionStore store(db);
  std::vector<std::int64_t> ids;
  for (int i = 0; i < 7; ++i) ids.push_back(store.create(mission(stepsOf(i), i), 1000 + i).first.id);
  CHECK(store.transition(ids[2], "assigned", "nearest idle vehicle", 2000, std::string("agv-1")));
  const auto page1 = store.list({std::nullopt, std::nullopt, 3, std::nullopt});
  REQUIRE(page1.size() == 3);
  CHECK(page1[0].id == ids[6]);
  CHECK(page1[2].id == ids[4]);
  const auto page2 = store.list({std::nullopt, std::nullopt, 3, page1.back().id});
  REQUIRE(page2.size() == 3);
  CHECK(page2[0].id == ids[3]);
  const auto page3 = store.list({std::nullopt, std::nullopt, 3, page2.back().id});
  CHECK(page3.size() == 1);
  const auto assigned = store.list({std::string("assigned"), std::nullopt, 50, std::nullopt});
  REQUIRE(assigned.size() == 1);
  CHECK(assigned[0].vehicle_id == "agv-1");
  CHECK(store.list({std::nullopt, std::string("agv-1"), 50, std::nullopt}).size() == 1);
  CHECK(store.countByState("queued") == 6);
  const auto ev = store.events(ids[2]);
  REQUIRE(ev.size() == 2);
  CHECK(ev[0].state == "queued");
  CHECK(ev[1].state == "assigned");
  CHECK(ev[1].reason == "nearest idle vehicle");
}

TEST_CASE("missions: final states are final, failures keep their reason, restarts see the unfinished") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MissionStore store(db);
  const auto a = store.create(mission("[]"), 1).first.id;
  const auto b = store.create(mission("[]"), 2).first.id;
  const auto c = store.create(mission("[]"), 3).first.id;
  CHECK(store.transition(a, "active", "driving", 10, std::string("agv-2"), 0));
  CHECK(store.transition(a, "failed", "unreachable: goal walled in", 20));
  CHECK_FALSE(store.transition(a, "active", "again", 30));  // final
  CHECK(store.get(a)->failure_reason == "unreachable: goal walled in");
  CHECK(store.transition(b, "cancelled", "cancelled by operator", 40));
  CHECK(store.transition(c, "paused", "device link lost", 50));
  store.note(c, "resumed after restart", 60);
  const auto open = store.unfinished();
  REQUIRE(open.size() == 1);
  CHECK(open[0].id == c);
  CHECK(store.events(c).back().reason == "resumed after restart");
  CHECK_THROWS_AS(store.transition(c, "flying", "x", 70), DbError);
  CHECK_FALSE(store.transition(12345, "active", "unknown id", 80));
  CHECK_FALSE(store.get(12345).has_value());
}

TEST_CASE("idempotency keys: a retried request returns the first mission, another request with the key is a conflict") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MissionStore store(db);
  const auto [first, o1] = store.create(mission("[1]"), 1, std::string("key-1"), "hash-a");
  CHECK(o1 == CreateOutcome::Created);
  const auto [again, o2] = store.create(mission("[1]"), 2, std::string("key-1"), "hash-a");
  CHECK(o2 == CreateOutcome::Replayed);
  CHECK(again.id == first.id);
  const auto [other, o3] = store.create(mission("[2]"), 3, std::string("key-1"), "hash-b");
  CHECK(o3 == CreateOutcome::KeyConflict);
  CHECK(other.id == first.id);
  CHECK(store.list({}).size() == 1);
  CHECK(store.create(mission("[3]"), 4, std::string("key-2"), "hash-a").second == CreateOutcome::Created);
  CHECK(store.list({}).size() == 2);
}

TEST_CASE("kill -9 while missions are being created: every acknowledged mission is there") {
  TempDir dir;
  const fs::path file = dir.path / "agvd.db";
  { Database init(file); }
  int pipefd[2];
  REQUIRE(::pipe(pipefd) == 0);
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    ::close(pipefd[0]);
    Database db(file);
    MissionStore store(db);
    for (int i = 0;; ++i) {
      const auto id = store.create(mission(stepsOf(i)), i).first.id;
      // Acknowledged only after create() returned, i.e. after the commit.
      const std::string line = std::to_string(id) + "\n";
      if (::write(pipefd[1], line.data(), line.size()) < 0) ::_exit(1);
    }
  }
  ::close(pipefd[1]);
  std::set<std::int64_t> acknowledged;
  std::string buf;
  char chunk[256];
  while (acknowledged.size() < 200) {
    const auto n = ::read(pipefd[0], chunk, sizeof chunk);
    REQUIRE(n > 0);
    buf.append(chunk, static_cast<std::size_t>(n));
    std::size_t nl;
    while ((nl = buf.find('\n')) != std::string::npos) {
      acknowledged.insert(std::stoll(buf.substr(0, nl)));
      buf.erase(0, nl + 1);
    }
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ::close(pipefd[0]);
  CHECK(WIFSIGNALED(status));
  Database db(file);
  MissionStore store(db);
  std::size_t found = 0;
  for (const auto id : acknowledged) found += store.get(id).has_value() ? 1 : 0;
  CHECK(found == acknowledged.size());
  CHECK(store.events(*acknowledged.rbegin()).size() == 1);
}

TEST_CASE("a database of the previous schema, as agvd wrote it, is upgraded with its rows intact", "[db][migration]") {
  TempDir dir;
  const fs::path file = dir.path / "agvd.db";
  {  // The fixture loaded into a file with SQLite alone, as the previous agvd left it.
    const fs::path fixture = fs::path(AGV_SOURCE_DIR) / "tests/db/fixtures/agvd-schema-v1.sql";
    std::ifstream in(fixture, std::ios::binary);
    REQUIRE(in);
    std::string sql(static_cast<std::size_t>(fs::file_size(fixture)), '\0');
    in.read(sql.data(), static_cast<std::streamsize>(sql.size()));
    REQUIRE(in.gcount() == static_cast<std::streamsize>(sql.size()));
    sqlite3* raw = nullptr;
    REQUIRE(sqlite3_open(file.c_str(), &raw) == SQLITE_OK);
    char* error = nullptr;
    const int rc = sqlite3_exec(raw, sql.c_str(), nullptr, nullptr, &error);
    INFO((error ? error : ""));
    sqlite3_free(error);
    sqlite3_close(raw);
    REQUIRE(rc == SQLITE_OK);
  }
  Database db(file);
  CHECK(db.schemaVersion() == Database::latestSchemaVersion());
  CHECK(Database::latestSchemaVersion() == 2);
  const auto count = [&db](const char* table) {
    Statement s(db, std::string("SELECT count(*) FROM ") + table);
    REQUIRE(s.step());
    return s.integer(0);
  };
  CHECK(count("maps") == 1);
  CHECK(count("stations") == 8);
  CHECK(count("missions") == 4);
  CHECK(count("mission_events") == 12);
  CHECK(count("api_keys") == 2);
  CHECK(count("idempotency_keys") == 3);
  // The rows read back through the stores as they were written.
  MissionStore missions(db);
  const auto m4 = missions.get(4);
  REQUIRE(m4);
  CHECK(m4->priority == 5);
  CHECK(m4->state == "queued");
  CHECK(m4->steps.find("B-west") != std::string::npos);
  const auto m1 = missions.get(1);
  REQUIRE(m1);
  CHECK(m1->state == "active");
  CHECK(m1->vehicle_id.has_value());
  CHECK(missions.events(1).size() >= 3);
  KeyStore keys(db);
  const auto listed = keys.list();
  CHECK(std::any_of(listed.begin(), listed.end(), [](const ApiKey& k) { return k.name == "wms" && k.role == "operator"; }));
  // The new table works, and the upgraded file opens again unchanged.
  CHECK_FALSE(db.setting("activeMap"));
  db.setSetting("activeMap", "1", 1);
  CHECK(db.setting("activeMap") == std::optional<std::string>("1"));
  db.setSetting("activeMap", "2", 2);
  CHECK(db.setting("activeMap") == std::optional<std::string>("2"));
  Database again(file);
  CHECK(again.schemaVersion() == 2);
  CHECK(again.setting("activeMap") == std::optional<std::string>("2"));
}

// --- maps and stations

namespace {

std::vector<std::uint8_t> cells(std::size_t n, std::uint8_t first) {
  std::vector<std::uint8_t> g(n);
  for (std::size_t i = 0; i < n; ++i) g[i] = static_cast<std::uint8_t>(first + i);
  return g;
}

std::int64_t rowCount(Database& db, const char* table) {
  Statement s(db, std::string("SELECT count(*) FROM ") + table);
  REQUIRE(s.step());
  return s.integer(0);
}

}  // namespace

TEST_CASE("maps: versions per name, listed by id, read with or without the grid, the newest by name") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MapStore maps(db);
  CHECK(maps.list().empty());
  CHECK(maps.nextVersion("hall") == 1);
  const auto hall1 = maps.add("hall", 3, 2, 0.3, 1.5, -2.0, cells(6, 0), "Moving AI", 1000);
  CHECK(hall1.version == 1);
  CHECK(hall1.grid.empty());
  const auto yard = maps.add("yard", 2, 2, 0.05, 0, 0, cells(4, 10), "ROS map_server", 1500);
  const auto hall2 = maps.add("hall", 4, 1, 0.5, 0, 0, cells(4, 20), "Moving AI", 2000);
  CHECK(yard.version == 1);
  CHECK(hall2.version == 2);
  CHECK(maps.nextVersion("hall") == 3);

  const auto all = maps.list();
  REQUIRE(all.size() == 3);
  CHECK(all[0].id == hall1.id);
  CHECK(all[1].id == yard.id);
  CHECK(all[2].id == hall2.id);
  for (const auto& m : all) CHECK(m.grid.empty());
  CHECK(all[0].name == "hall");
  CHECK(all[0].width == 3);
  CHECK(all[0].height == 2);
  CHECK(all[0].resolution == Approx(0.3));
  CHECK(all[0].origin_x == Approx(1.5));
  CHECK(all[0].origin_y == Approx(-2.0));
  CHECK(all[0].source == "Moving AI");
  CHECK(all[0].created_ms == 1000);

  const auto meta = maps.get(yard.id);
  REQUIRE(meta);
  CHECK(meta->grid.empty());
  CHECK(meta->source == "ROS map_server");
  const auto full = maps.get(yard.id, true);
  REQUIRE(full);
  CHECK(full->grid == cells(4, 10));
  CHECK(full->width == 2);
  CHECK_FALSE(maps.get(9999).has_value());
  CHECK_FALSE(maps.get(9999, true).has_value());

  const auto latest = maps.latestByName("hall");
  REQUIRE(latest);
  CHECK(latest->id == hall2.id);
  CHECK(latest->version == 2);
  CHECK(latest->grid.empty());
  CHECK(maps.latestByName("hall", true)->grid == cells(4, 20));
  CHECK_FALSE(maps.latestByName("nowhere").has_value());
}

TEST_CASE("maps: a grid of the wrong size or a map without cells is refused and nothing is stored") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MapStore maps(db);
  CHECK_THROWS_AS(maps.add("hall", 3, 2, 0.3, 0, 0, cells(5, 0), "x", 1), DbError);
  CHECK_THROWS_AS(maps.add("hall", 0, 2, 0.3, 0, 0, {}, "x", 1), DbError);
  CHECK_THROWS_AS(maps.add("hall", 1, 1, 0.0, 0, 0, cells(1, 0), "x", 1), DbError);
  CHECK(maps.list().empty());
  CHECK(maps.add("hall", 1, 1, 0.3, 0, 0, cells(1, 0), "x", 1).version == 1);
}

TEST_CASE("maps: the site map is stored once per name, across calls and a restart, stations are added but never changed") {
  TempDir dir;
  const auto file = dir.path / "agvd.db";
  const std::vector<Station> site_stations = {{"dock", 1, 2, 0.5, 0}, {"A-east", 3, 4, 0, 0}};
  std::int64_t id = 0;
  {
    Database db(file);
    MapStore maps(db);
    StationStore stations(db);
    id = maps.ensureSiteMap("warehouse", 3, 3, 0.3, 0.5, 0.5, cells(9, 0), site_stations, 1000);
    CHECK(id > 0);
    const auto map = maps.get(id, true);
    REQUIRE(map);
    CHECK(map->version == 1);
    CHECK(map->source == "site file");
    CHECK(map->grid == cells(9, 0));
    CHECK(map->created_ms == 1000);
    const auto listed = stations.list();
    REQUIRE(listed.size() == 2);
    CHECK(listed[0].name == "A-east");
    CHECK(listed[0].map_id == id);
    CHECK(listed[1].name == "dock");

    // Again, with another grid, a moved dock and one more station: the map stays, the dock too.
    const std::vector<Station> changed = {{"dock", 9, 9, 1, 0}, {"B-west", 5, 6, 0, 0}};
    CHECK(maps.ensureSiteMap("warehouse", 2, 2, 0.3, 0, 0, cells(4, 50), changed, 2000) == id);
    CHECK(rowCount(db, "maps") == 1);
    CHECK(maps.get(id, true)->grid == cells(9, 0));
    CHECK(stations.find("dock")->x == Approx(1));
    REQUIRE(stations.find("B-west"));
    CHECK(stations.find("B-west")->map_id == id);
    CHECK(rowCount(db, "stations") == 3);
  }
  Database db(file);
  MapStore maps(db);
  CHECK(maps.ensureSiteMap("warehouse", 3, 3, 0.3, 0.5, 0.5, cells(9, 0), site_stations, 3000) == id);
  CHECK(rowCount(db, "maps") == 1);
  CHECK(rowCount(db, "stations") == 3);
  CHECK(maps.get(id)->created_ms == 1000);
  // A newer version uploaded under the site's name is the one the site uses from then on.
  const auto v2 = maps.add("warehouse", 2, 2, 0.3, 0, 0, cells(4, 0), "Moving AI", 4000);
  CHECK(v2.version == 2);
  CHECK(maps.ensureSiteMap("warehouse", 3, 3, 0.3, 0.5, 0.5, cells(9, 0), {{"C", 0, 0, 0, 0}}, 5000) == v2.id);
  CHECK(StationStore(db).find("C")->map_id == v2.id);
}

TEST_CASE("stations: added once per name, found, listed by name, removed") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  const auto map_id = MapStore(db).add("hall", 1, 1, 0.3, 0, 0, {0}, "x", 1).id;
  StationStore stations(db);
  CHECK(stations.list().empty());
  CHECK(stations.add({"dock", 1.0, 2.0, 0.25, map_id}));
  CHECK(stations.add({"B", 3.0, 4.0, 0.0, map_id}));
  CHECK(stations.add({"a", 5.0, 6.0, -1.0, map_id}));
  CHECK_FALSE(stations.add({"dock", 7.0, 8.0, 1.0, map_id}));  // the name is taken: nothing changes

  const auto dock = stations.find("dock");
  REQUIRE(dock);
  CHECK(dock->x == Approx(1.0));
  CHECK(dock->y == Approx(2.0));
  CHECK(dock->theta == Approx(0.25));
  CHECK(dock->map_id == map_id);
  CHECK_FALSE(stations.find("nowhere").has_value());

  const auto listed = stations.list();
  REQUIRE(listed.size() == 3);
  CHECK(listed[0].name == "B");  // SQLite's binary order, as the API listed them
  CHECK(listed[1].name == "a");
  CHECK(listed[2].name == "dock");

  CHECK(stations.remove("B"));
  CHECK_FALSE(stations.remove("B"));
  CHECK_FALSE(stations.remove("nowhere"));
  CHECK(stations.list().size() == 2);
  CHECK_FALSE(stations.find("B").has_value());

  CHECK_THROWS_AS(stations.add({"lost", 0, 0, 0, 9999}), DbError);  // no such map
  CHECK_FALSE(stations.find("lost").has_value());
}

// --- API keys

TEST_CASE("keys: found by hash while active, listed, revoked once, admins counted") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  KeyStore keys(db);
  CHECK(keys.countActiveAdmins() == 0);
  const auto admin = keys.add("admin", "admin", "hash-admin", 100);
  const auto wms = keys.add("wms", "operator", "hash-wms", 200);
  const auto second = keys.add("admin 2", "admin", "hash-admin-2", 300);
  CHECK(admin.id != wms.id);
  CHECK(keys.countActiveAdmins() == 2);

  const auto found = keys.findActive("hash-wms");
  REQUIRE(found);
  CHECK(found->id == wms.id);
  CHECK(found->name == "wms");
  CHECK(found->role == "operator");
  CHECK(found->created_ms == 200);
  CHECK_FALSE(found->revoked_ms.has_value());
  CHECK_FALSE(keys.findActive("hash-nobody").has_value());

  CHECK(keys.revoke(second.id, 400));
  CHECK_FALSE(keys.revoke(second.id, 500));  // revoked already
  CHECK_FALSE(keys.revoke(9999, 500));       // no such key
  CHECK_FALSE(keys.findActive("hash-admin-2").has_value());
  CHECK(keys.countActiveAdmins() == 1);

  const auto listed = keys.list();
  REQUIRE(listed.size() == 3);
  CHECK(listed[0].id == admin.id);
  CHECK(listed[2].id == second.id);
  CHECK(listed[2].revoked_ms == std::optional<std::int64_t>(400));
  CHECK_FALSE(listed[0].revoked_ms.has_value());

  CHECK_THROWS_AS(keys.add("x", "root", "hash-x", 1), DbError);    // no such role
  CHECK_THROWS_AS(keys.add("y", "viewer", "hash-wms", 1), DbError);  // a hash is unique
  CHECK(keys.list().size() == 3);
}

// --- typed mission states, and the database's lock

namespace {

constexpr MissionState kAll[] = {MissionState::Queued,    MissionState::Assigned, MissionState::Active,
                                 MissionState::Paused,    MissionState::Completed, MissionState::Failed,
                                 MissionState::Cancelled};

}  // namespace

TEST_CASE("mission states: every state's string parses back to it, other strings are no state") {
  std::set<std::string_view> seen;
  for (const auto state : kAll) {
    const auto text = toString(state);
    CHECK(parseMissionState(text) == state);
    CHECK(isMissionState(text));
    CHECK(isFinalState(text) == isFinal(state));
    seen.insert(text);
  }
  CHECK(seen.size() == std::size(kAll));
  CHECK(toString(MissionState::Queued) == "queued");
  CHECK(toString(MissionState::Cancelled) == "cancelled");
  CHECK_FALSE(isFinal(MissionState::Queued));
  CHECK_FALSE(isFinal(MissionState::Assigned));
  CHECK_FALSE(isFinal(MissionState::Active));
  CHECK_FALSE(isFinal(MissionState::Paused));
  CHECK(isFinal(MissionState::Completed));
  CHECK(isFinal(MissionState::Failed));
  CHECK(isFinal(MissionState::Cancelled));
  for (const char* wrong : {"", "flying", "Queued", "QUEUED", " queued", "queued ", "cancel"}) {
    CHECK_FALSE(parseMissionState(wrong).has_value());
    CHECK_FALSE(isMissionState(wrong));
    CHECK_FALSE(isFinalState(wrong));
  }
}

TEST_CASE("missions: typed transitions and counts, as the strings do") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MissionStore store(db);
  const auto a = store.create(mission("[]"), 1).first.id;
  const auto b = store.create(mission("[]"), 2).first.id;
  CHECK(store.countByState(MissionState::Queued) == 2);
  CHECK(store.transition(a, MissionState::Active, "driving", 10, std::string("agv-1"), 0));
  CHECK(store.get(a)->state == "active");
  CHECK(store.get(a)->vehicle_id == "agv-1");
  CHECK(store.countByState(MissionState::Active) == 1);
  CHECK(store.countByState("active") == 1);
  CHECK(store.transition(a, MissionState::Failed, "unreachable", 20));
  CHECK(store.get(a)->failure_reason == "unreachable");
  CHECK_FALSE(store.transition(a, MissionState::Active, "again", 30));
  CHECK(store.transition(b, MissionState::Completed, "goal reached", 40));
  CHECK_FALSE(store.get(b)->failure_reason.has_value());
  CHECK(store.events(b).back().state == "completed");
  CHECK(store.countByState(MissionState::Queued) == 0);
  CHECK_FALSE(store.transition(12345, MissionState::Active, "unknown id", 50));
}

TEST_CASE("locking: 4 threads creating missions on one database without a mutex of their own") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MissionStore store(db);
  constexpr int kThreads = 4;
  constexpr int kEach = 200;
  std::vector<std::vector<std::int64_t>> ids(kThreads);
  std::vector<std::exception_ptr> errors(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      try {
        for (int i = 0; i < kEach; ++i) {
          ids[static_cast<std::size_t>(t)].push_back(store.create(mission(stepsOf(t)), i).first.id);
          if (i % 50 == 0) (void)store.countByState(MissionState::Queued);  // reads between the writes
        }
      } catch (...) {
        errors[static_cast<std::size_t>(t)] = std::current_exception();
      }
    });
  }
  for (auto& th : threads) th.join();
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  std::set<std::int64_t> distinct;
  for (const auto& v : ids) {
    CHECK(v.size() == kEach);
    distinct.insert(v.begin(), v.end());
  }
  CHECK(distinct.size() == kThreads * kEach);
  CHECK(store.countByState(MissionState::Queued) == kThreads * kEach);
  for (const auto id : {*distinct.begin(), *distinct.rbegin()}) CHECK(store.events(id).size() == 1);
}

TEST_CASE("locking: a held lock or transaction keeps other threads out and lets the holder's own calls in") {
  TempDir dir;
  Database db(dir.path / "agvd.db");
  MissionStore store(db);
  const auto waitsFor = [&](auto&& release) {
    std::atomic<bool> done{false};
    std::thread other([&] {
      (void)store.countByState(MissionState::Queued);
      done = true;
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const bool got_in = done.load();
    release();
    other.join();
    return !got_in && done.load();
  };
  {
    auto held = db.lock();
    const auto id = store.create(mission("[]"), 1).first.id;  // the holder's own calls work (recursive)
    CHECK(store.get(id).has_value());
    CHECK(waitsFor([&] { held.unlock(); }));  // another thread waits until the lock is released
  }
  {
    auto t = std::make_unique<Database::Transaction>(db);
    CHECK(store.countByState(MissionState::Queued) == 1);  // a read inside the transaction
    CHECK_THROWS_AS(store.create(mission("[]"), 2), DbError);  // transactions do not nest...
    CHECK(store.countByState(MissionState::Queued) == 1);      // ...and the outer one is untouched
    CHECK(waitsFor([&] {
      t->commit();
      t.reset();
    }));
  }
  CHECK(store.countByState(MissionState::Queued) == 1);
}
