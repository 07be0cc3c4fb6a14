// db/: a real SQLite file in a temporary directory; every test opens its own.
#include <catch2/catch.hpp>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include <sqlite3.h>

#include <algorithm>

#include "agv/db/database.hpp"
#include "agv/db/key_store.hpp"
#include "agv/db/mission_store.hpp"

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
