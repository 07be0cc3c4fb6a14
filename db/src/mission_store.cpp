#include "agv/db/mission_store.hpp"

#include <array>
#include <algorithm>

namespace agv::db {

namespace {

/// The one mapping, indexed by MissionState.
constexpr std::array<std::string_view, 7> kStates = {"queued", "assigned", "active", "paused",
                                                      "completed", "failed", "cancelled"};
static_assert(kStates.size() == static_cast<std::size_t>(MissionState::Cancelled) + 1);
constexpr const char* kColumns =
    "id, state, vehicle_id, requested_vehicle, priority, deadline, steps, current_step, failure_reason, created_at, updated_at";

Mission readMission(const Statement& s) {
  Mission m;
  m.id = s.integer(0);
  m.state = s.text(1);
  m.vehicle_id = s.optionalText(2);
  m.requested_vehicle = s.optionalText(3);
  m.priority = s.integer(4);
  if (!s.isNull(5)) m.deadline_ms = s.integer(5);
  m.steps = s.text(6);
  m.current_step = s.integer(7);
  m.failure_reason = s.optionalText(8);
  m.created_ms = s.integer(9);
  m.updated_ms = s.integer(10);
  return m;
}

}  // namespace

std::string_view toString(MissionState state) {
  const auto i = static_cast<std::size_t>(state);
  if (i >= kStates.size()) throw DbError("mission state " + std::to_string(i) + " out of range");
  return kStates[i];
}

std::optional<MissionState> parseMissionState(std::string_view s) {
  const auto it = std::find(kStates.begin(), kStates.end(), s);
  if (it == kStates.end()) return std::nullopt;
  return static_cast<MissionState>(it - kStates.begin());
}

bool isFinal(MissionState state) {
  return state == MissionState::Completed || state == MissionState::Failed || state == MissionState::Cancelled;
}

bool isMissionState(std::string_view s) { return parseMissionState(s).has_value(); }
bool isFinalState(std::string_view s) {
  const auto state = parseMissionState(s);
  return state && isFinal(*state);
}

void MissionStore::appendEvent(std::int64_t id, std::string_view state, std::string_view reason, std::int64_t now_ms) {
  Statement e(db_, "INSERT INTO mission_events (mission_id, time, state, reason) VALUES (?, ?, ?, ?)");
  e.bind(1, id).bind(2, now_ms).bind(3, state).bind(4, reason).run();
}

std::pair<Mission, CreateOutcome> MissionStore::create(Mission m, std::int64_t now_ms,
                                                       const std::optional<std::string>& key, std::string_view hash) {
  Database::Transaction t(db_);  // holds the lock
  if (key) {
    Statement q(db_, "SELECT request_hash, mission_id FROM idempotency_keys WHERE key = ?");
    q.bind(1, std::string_view(*key));
    if (q.step()) {
      const bool same = q.text(0) == hash;
      const auto first = get(q.integer(1));
      if (!first) throw DbError(db_.file().string() + ": idempotency key without its mission");
      return {*first, same ? CreateOutcome::Replayed : CreateOutcome::KeyConflict};
    }
  }
  m.state = "queued";
  m.created_ms = m.updated_ms = now_ms;
  Statement s(db_,
              "INSERT INTO missions (state, vehicle_id, requested_vehicle, priority, deadline, steps, current_step, "
              "failure_reason, created_at, updated_at) VALUES (?, NULL, ?, ?, ?, ?, 0, NULL, ?, ?)");
  s.bind(1, std::string_view(m.state)).bind(2, m.requested_vehicle).bind(3, m.priority);
  if (m.deadline_ms) {
    s.bind(4, *m.deadline_ms);
  } else {
    s.bindNull(4);
  }
  s.bind(5, std::string_view(m.steps)).bind(6, now_ms).bind(7, now_ms).run();
  m.id = db_.lastInsertId();
  appendEvent(m.id, "queued", "accepted", now_ms);
  if (key) {
    Statement k(db_, "INSERT INTO idempotency_keys (key, request_hash, mission_id, created_at) VALUES (?, ?, ?, ?)");
    k.bind(1, std::string_view(*key)).bind(2, hash).bind(3, m.id).bind(4, now_ms).run();
  }
  t.commit();
  return {m, CreateOutcome::Created};
}

std::optional<Mission> MissionStore::get(std::int64_t id) {
  const auto held = db_.lock();
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM missions WHERE id = ?");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return readMission(s);
}

std::vector<Mission> MissionStore::list(const MissionFilter& f) {
  const auto held = db_.lock();
  std::string sql = std::string("SELECT ") + kColumns + " FROM missions WHERE 1";
  if (f.state) sql += " AND state = ?";
  if (f.vehicle_id) sql += " AND vehicle_id = ?";
  if (f.before_id) sql += " AND id < ?";
  sql += " ORDER BY id DESC LIMIT ?";
  Statement s(db_, sql);
  int i = 1;
  if (f.state) s.bind(i++, std::string_view(*f.state));
  if (f.vehicle_id) s.bind(i++, std::string_view(*f.vehicle_id));
  if (f.before_id) s.bind(i++, *f.before_id);
  s.bind(i, static_cast<std::int64_t>(std::clamp(f.limit, 1, 1000)));
  std::vector<Mission> out;
  while (s.step()) out.push_back(readMission(s));
  return out;
}

bool MissionStore::transition(std::int64_t id, std::string_view state, std::string_view reason, std::int64_t now_ms,
                              const std::optional<std::string>& vehicle_id, std::optional<std::int64_t> step) {
  const auto parsed = parseMissionState(state);
  if (!parsed) throw DbError("unknown mission state '" + std::string(state) + "'");
  return transition(id, *parsed, reason, now_ms, vehicle_id, step);
}

bool MissionStore::transition(std::int64_t id, MissionState to, std::string_view reason, std::int64_t now_ms,
                              const std::optional<std::string>& vehicle_id, std::optional<std::int64_t> step) {
  const std::string_view state = toString(to);
  Database::Transaction t(db_);  // holds the lock
  const auto m = get(id);
  if (!m || isFinalState(m->state)) return false;
  Statement s(db_,
              "UPDATE missions SET state = ?, vehicle_id = COALESCE(?, vehicle_id), current_step = COALESCE(?, current_step), "
              "failure_reason = ?, updated_at = ? WHERE id = ?");
  s.bind(1, state).bind(2, vehicle_id);
  if (step) {
    s.bind(3, *step);
  } else {
    s.bindNull(3);
  }
  if (to == MissionState::Failed || to == MissionState::Cancelled) {
    s.bind(4, reason);
  } else {
    s.bindNull(4);
  }
  s.bind(5, now_ms).bind(6, id).run();
  appendEvent(id, state, reason, now_ms);
  t.commit();
  return true;
}

void MissionStore::note(std::int64_t id, std::string_view reason, std::int64_t now_ms) {
  Database::Transaction t(db_);  // holds the lock
  const auto m = get(id);
  if (!m) throw DbError("no mission " + std::to_string(id));
  appendEvent(id, m->state, reason, now_ms);
  t.commit();
}

std::vector<MissionEvent> MissionStore::events(std::int64_t mission_id) {
  const auto held = db_.lock();
  Statement s(db_, "SELECT id, mission_id, time, state, reason FROM mission_events WHERE mission_id = ? ORDER BY id");
  s.bind(1, mission_id);
  std::vector<MissionEvent> out;
  while (s.step()) out.push_back({s.integer(0), s.integer(1), s.integer(2), s.text(3), s.text(4)});
  return out;
}

std::vector<Mission> MissionStore::unfinished() {
  const auto held = db_.lock();
  Statement s(db_, std::string("SELECT ") + kColumns +
                       " FROM missions WHERE state IN ('queued','assigned','active','paused') ORDER BY id");
  std::vector<Mission> out;
  while (s.step()) out.push_back(readMission(s));
  return out;
}

std::int64_t MissionStore::countByState(std::string_view state) {
  const auto held = db_.lock();
  Statement s(db_, "SELECT COUNT(*) FROM missions WHERE state = ?");
  s.bind(1, state);
  return s.step() ? s.integer(0) : 0;
}

std::int64_t MissionStore::countByState(MissionState state) { return countByState(toString(state)); }

}  // namespace agv::db
