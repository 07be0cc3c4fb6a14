#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "agv/db/database.hpp"

namespace agv::db {

/// The states of a mission. Completed, Failed and Cancelled are final.
enum class MissionState { Queued, Assigned, Active, Paused, Completed, Failed, Cancelled };

/// The state's one string, as stored in the database and spoken by the API: queued, assigned,
/// active, paused, completed, failed, cancelled.
std::string_view toString(MissionState state);
/// The state a string names; nullopt for any other string (exact, lower case).
std::optional<MissionState> parseMissionState(std::string_view s);
bool isFinal(MissionState state);

/// The same on strings (what the server still compares): isMissionState is true for one of the
/// strings above, isFinalState for the string of a final state.
bool isMissionState(std::string_view s);
bool isFinalState(std::string_view s);

struct Mission {
  std::int64_t id = 0;
  std::string state = "queued";
  std::optional<std::string> vehicle_id;         ///< the vehicle driving it, once assigned
  std::optional<std::string> requested_vehicle;  ///< the vehicle the client named, if any
  std::int64_t priority = 0;
  std::optional<std::int64_t> deadline_ms;       ///< Unix time in ms
  std::string steps;                             ///< the steps as the server encodes them (JSON)
  std::int64_t current_step = 0;
  std::optional<std::string> failure_reason;
  std::int64_t created_ms = 0;
  std::int64_t updated_ms = 0;
};

struct MissionEvent {
  std::int64_t id = 0;
  std::int64_t mission_id = 0;
  std::int64_t time_ms = 0;
  std::string state;
  std::string reason;
};

struct MissionFilter {
  std::optional<std::string> state;
  std::optional<std::string> vehicle_id;
  int limit = 50;
  std::optional<std::int64_t> before_id;  ///< the cursor: missions older than this one
};

/// What create() did with an idempotency key.
enum class CreateOutcome { Created, Replayed, KeyConflict };

/// Missions and their append-only history in the database. Every change is one transaction
/// that also appends the event, committed (synchronous=FULL) before the call returns. Thread-safe:
/// every call holds the database's lock (Database::lock()) throughout.
class MissionStore {
 public:
  explicit MissionStore(Database& db) : db_(db) {}

  /// Stores a new mission (state queued) and its first event. With an idempotency key: a key
  /// seen before with the same request hash returns that mission (Replayed), with another
  /// request hash nothing is stored (KeyConflict, the first mission returned).
  std::pair<Mission, CreateOutcome> create(Mission m, std::int64_t now_ms,
                                           const std::optional<std::string>& idempotency_key = std::nullopt,
                                           std::string_view request_hash = {});
  std::optional<Mission> get(std::int64_t id);
  /// Newest first.
  std::vector<Mission> list(const MissionFilter& filter);
  /// Moves a mission to `state` with a reason (and the vehicle, the step, a failure reason where
  /// given); appends the event. Returns false (and changes nothing) if it is already final.
  bool transition(std::int64_t id, std::string_view state, std::string_view reason, std::int64_t now_ms,
                  const std::optional<std::string>& vehicle_id = std::nullopt,
                  std::optional<std::int64_t> current_step = std::nullopt);
  bool transition(std::int64_t id, MissionState state, std::string_view reason, std::int64_t now_ms,
                  const std::optional<std::string>& vehicle_id = std::nullopt,
                  std::optional<std::int64_t> current_step = std::nullopt);
  /// Appends an event without changing the state (e.g. "resumed after restart").
  void note(std::int64_t id, std::string_view reason, std::int64_t now_ms);
  std::vector<MissionEvent> events(std::int64_t mission_id);
  /// Missions not final (queued, assigned, active, paused), oldest first: what a restart resumes.
  std::vector<Mission> unfinished();
  std::int64_t countByState(std::string_view state);
  std::int64_t countByState(MissionState state);

 private:
  void appendEvent(std::int64_t id, std::string_view state, std::string_view reason, std::int64_t now_ms);
  Database& db_;
};

}  // namespace agv::db
