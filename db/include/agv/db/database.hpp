#pragma once

#include <cstdint>
#include <filesystem>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

struct sqlite3;
struct sqlite3_stmt;

namespace agv::db {

/// A database error; the message names the file and what SQLite said.
struct DbError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Database;

/// A prepared statement: bind by position (1-based), step, read columns (0-based). A statement
/// takes no lock of its own: code that uses one outside the stores holds `db.lock()` from before
/// it is prepared until it (and any lastInsertId()/changes() read after it) is done.
class Statement {
 public:
  Statement(Database& db, std::string_view sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view value);
  Statement& bindBlob(int index, const std::vector<std::uint8_t>& value);
  Statement& bindNull(int index);
  Statement& bind(int index, const std::optional<std::string>& value);
  /// true while a row is available; false when done.
  bool step();
  /// Runs a statement that returns no rows.
  void run();
  void reset();

  std::int64_t integer(int column) const;
  double real(int column) const;
  std::string text(int column) const;
  std::optional<std::string> optionalText(int column) const;
  std::vector<std::uint8_t> blob(int column) const;
  bool isNull(int column) const;

 private:
  Database& db_;
  sqlite3_stmt* stmt_ = nullptr;
};

/// One SQLite file: WAL journal, foreign keys on, synchronous=FULL (a committed transaction is on
/// disk before commit returns, so what was acknowledged survives kill -9 and power loss), and the
/// schema migrations applied in order at open (PRAGMA user_version counts them).
///
/// Threads: the one connection is guarded by the database's own recursive mutex, lock(). Every
/// public method of the stores (MissionStore, KeyStore, MapStore, StationStore) and exec(),
/// schemaVersion(), setting(), setSetting() hold it for their whole duration, and a Transaction
/// holds it from BEGIN to COMMIT or ROLLBACK; so the stores are thread-safe through it, each store
/// call is atomic with respect to other threads, and a store call made while holding lock() or
/// inside a Transaction on the same thread works (the mutex is recursive). Callers need no mutex
/// of their own; they take lock() only to make several calls one unit, or around raw Statements
/// (see Statement) and lastInsertId()/changes(), which are per connection.
class Database {
 public:
  /// Opens or creates `file` and migrates it to the newest schema.
  explicit Database(const std::filesystem::path& file);
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  void exec(std::string_view sql);
  int schemaVersion();
  static int latestSchemaVersion();
  /// A site-wide setting (table settings), nullopt if never set.
  std::optional<std::string> setting(std::string_view key);
  void setSetting(std::string_view key, std::string_view value, std::int64_t now_ms);
  std::int64_t lastInsertId() const;
  int changes() const;
  const std::filesystem::path& file() const { return file_; }
  sqlite3* handle() const { return db_; }
  [[noreturn]] void fail(std::string_view what) const;
  /// The connection's lock (recursive): held, no other thread uses the connection.
  [[nodiscard]] std::unique_lock<std::recursive_mutex> lock() const { return std::unique_lock(mutex_); }

  /// A transaction: BEGIN IMMEDIATE now, COMMIT by commit(), ROLLBACK if destroyed before. Holds
  /// the database's lock for its lifetime. Transactions do not nest (SQLite refuses a second BEGIN).
  class Transaction {
   public:
    explicit Transaction(Database& db);
    ~Transaction();
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    void commit();

   private:
    Database& db_;
    std::unique_lock<std::recursive_mutex> lock_;  ///< taken before BEGIN, released after COMMIT/ROLLBACK
    bool done_ = false;
  };

 private:
  void migrate();

  std::filesystem::path file_;
  sqlite3* db_ = nullptr;
  mutable std::recursive_mutex mutex_;
};

}  // namespace agv::db
