#include "agv/server/fleet.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>


namespace agv::server {

using json = nlohmann::json;

// --- FleetManager ------------------------------------------------------------------------------------

std::string FleetManager::encodeSteps(const std::vector<MissionStep>& steps) {
  json a = json::array();
  for (const auto& s : steps) {
    json j = {{"x", s.x}, {"y", s.y}, {"theta", s.theta}};
    if (s.station) j["station"] = *s.station;
    a.push_back(j);
  }
  return a.dump();
}

std::vector<MissionStep> FleetManager::decodeSteps(const std::string& text) {
  std::vector<MissionStep> out;
  const json a = json::parse(text, nullptr, false);
  if (!a.is_array()) return out;
  for (const auto& j : a) {
    if (!j.is_object()) continue;
    MissionStep s;
    s.x = j.value("x", 0.0);
    s.y = j.value("y", 0.0);
    s.theta = j.value("theta", 0.0);
    if (j.contains("station") && j["station"].is_string()) s.station = j["station"].get<std::string>();
    out.push_back(s);
  }
  return out;
}

FleetManager::FleetManager(db::MissionStore& store, SiteMap& site, std::vector<FleetVehicle*> vehicles, Clock now)
    : store_(store), site_(site), vehicles_(std::move(vehicles)), now_(std::move(now)) {
  for (auto* v : vehicles_) v->setListener([this] { wake(); });
}

FleetManager::~FleetManager() {
  stop();
  for (auto* v : vehicles_) v->setListener({});
}

void FleetManager::onEvent(EventSink sink) {
  std::lock_guard lock(mutex_);
  sinks_.push_back(std::move(sink));
}

void FleetManager::onError(std::function<void(const std::string&)> log) {
  std::lock_guard lock(mutex_);
  error_log_ = std::move(log);
}

FleetVehicle* FleetManager::vehicle(const std::string& id) const {
  for (auto* v : vehicles_) {
    if (v->id() == id) return v;
  }
  return nullptr;
}

std::optional<std::int64_t> FleetManager::missionOf(const std::string& vehicle_id) const {
  std::lock_guard lock(mutex_);
  const auto it = active_.find(vehicle_id);
  if (it == active_.end()) return std::nullopt;
  return it->second.mission;
}

std::size_t FleetManager::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

std::uint64_t FleetManager::rounds() const {
  std::lock_guard lock(mutex_);
  return rounds_;
}

std::uint64_t FleetManager::failedRounds() const {
  std::lock_guard lock(mutex_);
  return failed_rounds_;
}

void FleetManager::wake() {
  {
    std::lock_guard lock(wake_mutex_);
    woken_ = true;
  }
  wake_cv_.notify_one();
}

bool FleetManager::transition(std::int64_t id, db::MissionState state, const std::string& reason,
                              const std::optional<std::string>& vehicle, std::optional<std::int64_t> step) {
  const std::int64_t at = now_();
  if (!store_.transition(id, state, reason, at, vehicle, step)) return false;
  // The event as written (not the store's last one, which a concurrent transition may have
  // followed already), and the mission as it is now.
  db::MissionEvent e;
  e.mission_id = id;
  e.time_ms = at;
  e.state = std::string(db::toString(state));
  e.reason = reason;
  const auto m = store_.get(id);
  if (!m) return true;
  std::vector<EventSink> sinks;
  std::function<void(const std::string&)> log;
  {
    std::lock_guard lock(mutex_);
    sinks = sinks_;
    log = error_log_;
  }
  // A sink is told, no more: one that throws must not undo what the fleet does next.
  for (const auto& sink : sinks) {
    try {
      sink(e, *m);
    } catch (const std::exception& ex) {
      const std::string line = "fleet: an event sink failed for mission " + std::to_string(id) + ": " + ex.what();
      if (log) {
        log(line);
      } else {
        std::fprintf(stderr, "agvd: %s\n", line.c_str());
      }
    }
  }
  return true;
}

void FleetManager::enqueue(const db::Mission& m) {
  Queued q;
  q.mission = m.id;
  q.priority = m.priority;
  q.deadline_ms = m.deadline_ms;
  q.requested_vehicle = m.requested_vehicle;
  q.steps = decodeSteps(m.steps);
  if (!q.steps.empty()) {
    q.step = static_cast<std::size_t>(std::clamp<std::int64_t>(m.current_step, 0, static_cast<std::int64_t>(q.steps.size()) - 1));
  }
  std::lock_guard lock(mutex_);
  // The order of service: priority, then deadline, then age (ids grow with age).
  const auto before = [](const Queued& a, const Queued& b) {
    if (a.priority != b.priority) return a.priority > b.priority;
    const auto da = a.deadline_ms.value_or(INT64_MAX), db = b.deadline_ms.value_or(INT64_MAX);
    if (da != db) return da < db;
    return a.mission < b.mission;
  };
  queue_.insert(std::upper_bound(queue_.begin(), queue_.end(), q, before), std::move(q));
}

std::pair<db::Mission, db::CreateOutcome> FleetManager::submit(db::Mission m, const std::optional<std::string>& idempotency_key,
                                                                std::string_view request_hash) {
  auto created = store_.create(std::move(m), now_(), idempotency_key, request_hash);
  if (created.second == db::CreateOutcome::Created) {
    enqueue(created.first);
    wake();
  }
  return created;
}

void FleetManager::recover() {
  // Interrupted missions: queued again, keeping their vehicle and step, with an event saying so.
  for (const auto& m : store_.unfinished()) {
    if (m.state != "queued") {
      transition(m.id, db::MissionState::Queued,
                 "agvd restarted: interrupted at step " + std::to_string(m.current_step + 1) + ", queued again");
    } else {
      store_.note(m.id, "agvd restarted: still queued", now_());
    }
    enqueue(m);
  }
}

void FleetManager::start() {
  recover();
  worker_ = devices::io::Worker("fleet", [this](std::stop_token stop) { run(stop); });
}

void FleetManager::stop() {
  if (!worker_.running()) return;
  worker_.requestStop();  // the wait below ends on the token
  worker_.stop();
}

void FleetManager::run(std::stop_token stop) {
  while (!stop.stop_requested()) {
    try {
      tick();
    } catch (const std::exception& e) {
      // A database that refused a write (a full disk): this round's change is not made (the
      // database is written first) and the next round tries again. Logged and counted.
      std::function<void(const std::string&)> log;
      {
        std::lock_guard lock(mutex_);
        ++failed_rounds_;
        log = error_log_;
      }
      const std::string line = std::string("fleet: a round failed: ") + e.what();
      if (log) {
        log(line);
      } else {
        std::fprintf(stderr, "agvd: %s\n", line.c_str());
      }
    }
    std::unique_lock lock(wake_mutex_);
    wake_cv_.wait_for(lock, stop, std::chrono::milliseconds(100), [this] { return woken_; });
    woken_ = false;
  }
}

void FleetManager::tick() {
  std::lock_guard round(round_mutex_);
  {
    std::lock_guard lock(mutex_);
    ++rounds_;
  }
  driveActive();
  assign();
}

void FleetManager::driveActive() {
  std::vector<std::pair<std::string, Active>> active;
  {
    std::lock_guard lock(mutex_);
    active.assign(active_.begin(), active_.end());
  }
  for (auto& [vid, a] : active) {
    FleetVehicle* v = vehicle(vid);
    if (!v) continue;
    const bool online = v->online();
    bool finished = false;
    // A goal goes out only while the mission is still this vehicle's, checked and sent under the
    // fleet's lock: a cancel between this round's copy and the send erases it first (and halts
    // after), so a cancelled mission's next step never sets a vehicle moving without a mission.
    const auto sendIfStillActive = [&] {
      std::lock_guard lock(mutex_);
      const auto it = active_.find(vid);
      if (it == active_.end() || it->second.mission != a.mission) return false;
      const MissionStep& s = a.steps.at(a.step);
      a.goal = v->goTo({s.x, s.y, s.theta});
      it->second.goal = a.goal;
      it->second.step = a.step;
      return true;
    };
    if (!online && !a.paused_offline) {
      // Name the links that are not up, and what the loop says of them.
      const auto snap = v->snapshot();
      std::string which;
      for (const auto& [name, state] : {std::pair{"lms151", snap.lms151}, std::pair{"nav200", snap.nav200}, std::pair{"motor", snap.motor}}) {
        if (state != "up") which += std::string(which.empty() ? "" : ", ") + name + " " + state;
      }
      std::string why;
      for (const auto& al : snap.alarms) {
        if (!al.device.empty()) why += std::string(why.empty() ? "" : "; ") + al.device + ": " + al.message;
      }
      v->halt();
      a.paused_offline = true;
      transition(a.mission, db::MissionState::Paused,
                 "device link of " + vid + " lost" + (which.empty() ? "" : " (" + which + ")") + (why.empty() ? "" : ": " + why));
    } else if (online && a.paused_offline && !v->paused()) {
      a.paused_offline = false;
      if (!sendIfStillActive()) continue;  // cancelled meanwhile
      transition(a.mission, db::MissionState::Active, "device link of " + vid + " back; resuming step " + std::to_string(a.step + 1));
    } else if (const auto snap = v->snapshot(); online && !a.paused_offline && (snap.state == "error") != a.paused_error) {
      // The vehicle stands in error (its loop keeps the goal): the mission says so, and goes on
      // once the error is cleared.
      a.paused_error = snap.state == "error";
      if (a.paused_error) {
        transition(a.mission, db::MissionState::Paused, "vehicle " + vid + " in error: " + snap.error);
      } else {
        transition(a.mission, db::MissionState::Active, "vehicle " + vid + " error cleared; resuming step " + std::to_string(a.step + 1));
      }
    } else if (!a.paused_offline && !a.paused_operator && !a.paused_error) {
      const auto r = v->goalResult();
      if (r.goal == a.goal && r.arrived) {
        if (a.step + 1 < a.steps.size()) {
          // Written first: a database that refuses it leaves the step as it was, to be tried again.
          if (!transition(a.mission, db::MissionState::Active,
                          "step " + std::to_string(a.step + 1) + " reached; driving to step " + std::to_string(a.step + 2),
                          std::nullopt, static_cast<std::int64_t>(a.step + 1))) {
            continue;  // final meanwhile (cancelled): its cancel takes it off the vehicle
          }
          ++a.step;
          if (!sendIfStillActive()) continue;  // cancelled meanwhile
        } else {
          transition(a.mission, db::MissionState::Completed, "goal reached");
          finished = true;
        }
      } else if (r.goal == a.goal && r.failed) {
        transition(a.mission, db::MissionState::Failed, r.reason.empty() ? "unreachable" : r.reason);
        finished = true;
      }
    }
    std::lock_guard lock(mutex_);
    const auto it = active_.find(vid);
    if (it == active_.end() || it->second.mission != a.mission) continue;  // cancelled meanwhile
    if (finished) {
      active_.erase(it);
    } else {
      it->second.step = a.step;
      it->second.goal = a.goal;
      it->second.paused_offline = a.paused_offline;
      it->second.paused_error = a.paused_error;
    }
  }
}

void FleetManager::assign() {
  std::vector<Queued> queue;
  std::vector<FleetVehicle*> idle;
  {
    std::lock_guard lock(mutex_);
    if (queue_.empty()) return;
    queue = queue_;
    for (auto* v : vehicles_) {
      if (!active_.count(v->id())) idle.push_back(v);
    }
  }
  std::vector<std::pair<FleetVehicle*, VehicleSnapshot>> ready;
  for (auto* v : idle) {
    auto snap = v->snapshot();
    if (snap.state == "idle" && snap.localized) ready.emplace_back(v, std::move(snap));
  }
  const auto dequeue = [this](std::int64_t id) {
    std::lock_guard lock(mutex_);
    queue_.erase(std::remove_if(queue_.begin(), queue_.end(), [id](const Queued& q) { return q.mission == id; }), queue_.end());
  };
  for (auto& q : queue) {
    if (q.steps.empty()) {
      transition(q.mission, db::MissionState::Failed, "the mission has no steps");
      dequeue(q.mission);
      continue;
    }
    if (ready.empty()) break;  // no idle vehicle now: the rest stay queued
    const MissionStep& target = q.steps[q.step];
    const planner::Pose2 goal{target.x, target.y, target.theta};
    std::size_t best = ready.size();
    double best_length = 0.0;
    bool by_path = false;
    for (std::size_t i = 0; i < ready.size(); ++i) {
      if (q.requested_vehicle && *q.requested_vehicle != ready[i].first->id()) continue;
      const planner::Pose2& at = ready[i].second.pose;
      const auto length = site_.pathLength(at, goal);
      // A vehicle with a path beats one without; without any, the nearest as the crow flies
      // (what its scanners saw may be clutter that its own planner will find a way around).
      const double l = length ? *length : std::hypot(goal.x - at.x, goal.y - at.y);
      if (best == ready.size() || (length && !by_path) || ((length.has_value() == by_path) && l < best_length)) {
        best = i;
        best_length = l;
        by_path = length.has_value();
      }
    }
    if (best == ready.size()) continue;  // the vehicle it names is busy
    FleetVehicle* v = ready[best].first;
    char why[160];
    std::snprintf(why, sizeof why, "assigned to %s (%s %.1f m)", v->id().c_str(), by_path ? "planned path" : "straight line", best_length);
    if (!transition(q.mission, db::MissionState::Assigned, why, v->id())) {  // cancelled meanwhile
      dequeue(q.mission);
      continue;
    }
    Active a;
    a.mission = q.mission;
    a.steps = q.steps;
    a.step = q.step;
    {
      std::lock_guard lock(mutex_);
      // A cancel between the write above and here took it out of the queue: it is not driven.
      const auto it = std::find_if(queue_.begin(), queue_.end(), [&](const Queued& x) { return x.mission == q.mission; });
      if (it == queue_.end()) continue;
      queue_.erase(it);
      const MissionStep& s = a.steps[a.step];
      a.goal = v->goTo({s.x, s.y, s.theta});
      active_[v->id()] = a;
    }
    ready.erase(ready.begin() + static_cast<std::ptrdiff_t>(best));
    transition(q.mission, db::MissionState::Active, "driving to step " + std::to_string(q.step + 1) + " of " + std::to_string(q.steps.size()));
  }
}

bool FleetManager::cancel(std::int64_t id, const std::string& reason) {
  const auto m = store_.get(id);
  // Written first: a database that refuses the write (a full disk) throws here, and the mission
  // stays what it was, driven on, instead of dropped by the fleet while the database keeps it.
  // A mission final already is not cancelled, but nothing of it is left queued or driven.
  const bool cancelled = m && !db::isFinalState(m->state) && transition(id, db::MissionState::Cancelled, reason);
  std::string driving;
  {
    std::lock_guard lock(mutex_);
    queue_.erase(std::remove_if(queue_.begin(), queue_.end(), [id](const Queued& q) { return q.mission == id; }), queue_.end());
    for (const auto& [vid, a] : active_) {
      if (a.mission == id) driving = vid;
    }
    if (!driving.empty()) active_.erase(driving);
  }
  if (!driving.empty()) {
    if (auto* v = vehicle(driving)) v->halt();
  }
  wake();
  return cancelled;
}

std::optional<std::string> FleetManager::vehicleAction(const std::string& vid, const std::string& action, const std::string& who) {
  FleetVehicle* v = vehicle(vid);
  if (!v) return "unknown vehicle";
  std::optional<std::int64_t> mission;
  {
    std::lock_guard lock(mutex_);
    if (const auto it = active_.find(vid); it != active_.end()) mission = it->second.mission;
  }
  const auto setOperatorPause = [&](bool paused) {
    std::lock_guard lock(mutex_);
    if (const auto it = active_.find(vid); it != active_.end()) it->second.paused_operator = paused;
  };
  if (action == "pause") {
    v->setPaused(true);
    if (mission) {
      setOperatorPause(true);
      transition(*mission, db::MissionState::Paused, "paused by " + who);
    }
  } else if (action == "resume") {
    v->setPaused(false);
    if (mission) {
      setOperatorPause(false);
      transition(*mission, db::MissionState::Active, "resumed by " + who);
    }
  } else if (action == "stop") {
    v->setPaused(false);
    v->halt();
    if (mission) cancel(*mission, "vehicle stopped by " + who);
  } else if (action == "resetError") {
    v->resetError();
  } else {
    return "unknown action '" + action + "' (pause, resume, stop, resetError)";
  }
  wake();
  return std::nullopt;
}

}  // namespace agv::server
