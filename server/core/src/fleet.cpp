#include "agv/server/fleet.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "agv/planner/inflation.hpp"
#include "agv/planner/planner.hpp"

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

FleetManager::FleetManager(db::MissionStore& store, std::mutex& db_mutex, std::vector<VehicleRuntime*> vehicles, Clock now)
    : store_(store), db_mutex_(db_mutex), vehicles_(std::move(vehicles)), now_(std::move(now)) {}

FleetManager::~FleetManager() { stop(); }

void FleetManager::onEvent(EventSink sink) {
  std::lock_guard lock(mutex_);
  sinks_.push_back(std::move(sink));
}

VehicleRuntime* FleetManager::vehicle(const std::string& id) const {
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

void FleetManager::transition(std::int64_t id, const std::string& state, const std::string& reason,
                              const std::optional<std::string>& vehicle, std::optional<std::int64_t> step) {
  std::optional<db::Mission> m;
  std::optional<db::MissionEvent> e;
  {
    std::lock_guard lock(db_mutex_);
    if (!store_.transition(id, state, reason, now_(), vehicle, step)) return;
    m = store_.get(id);
    const auto events = store_.events(id);
    if (!events.empty()) e = events.back();
  }
  if (!m || !e) return;
  std::vector<EventSink> sinks;
  {
    std::lock_guard lock(mutex_);
    sinks = sinks_;
  }
  for (const auto& s : sinks) s(*e, *m);
}

void FleetManager::start() {
  // Interrupted missions: queued again, keeping their vehicle and step, with an event saying so.
  std::vector<db::Mission> open;
  {
    std::lock_guard lock(db_mutex_);
    open = store_.unfinished();
  }
  for (const auto& m : open) {
    if (m.state != "queued") {
      transition(m.id, "queued", "agvd restarted: interrupted at step " + std::to_string(m.current_step + 1) + ", queued again");
    } else {
      std::lock_guard lock(db_mutex_);
      store_.note(m.id, "agvd restarted: still queued", now_());
    }
  }
  stopping_ = false;
  thread_ = std::thread([this] {
    while (!stopping_) {
      try {
        tick();
      } catch (const std::exception&) {
        // A database error in one round (disk full, locked): the next round tries again.
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
}

void FleetManager::stop() {
  stopping_ = true;
  if (thread_.joinable()) thread_.join();
}

void FleetManager::sendStep(VehicleRuntime& v, Active& a, const std::vector<MissionStep>& steps) {
  const MissionStep& s = steps.at(a.step);
  a.goal = v.goTo({s.x, s.y, s.theta});
}

void FleetManager::tick() {
  // 1. Missions being driven.
  std::vector<std::pair<std::string, Active>> active;
  {
    std::lock_guard lock(mutex_);
    active.assign(active_.begin(), active_.end());
  }
  for (auto& [vid, a] : active) {
    VehicleRuntime* v = vehicle(vid);
    std::optional<db::Mission> m;
    {
      std::lock_guard lock(db_mutex_);
      m = store_.get(a.mission);
    }
    if (!v || !m || db::isFinalState(m->state)) {  // cancelled meanwhile
      std::lock_guard lock(mutex_);
      active_.erase(vid);
      continue;
    }
    const auto steps = decodeSteps(m->steps);
    const bool online = v->online();
    bool finished = false;
    // A goal goes out only while the mission is still this vehicle's, checked and sent under the
    // fleet's lock: a cancel between this round's read and the send erases it first (and halts
    // after), so a cancelled mission's next step never sets a vehicle moving without a mission.
    const auto sendIfStillActive = [&] {
      std::lock_guard lock(mutex_);
      const auto it = active_.find(vid);
      if (it == active_.end() || it->second.mission != a.mission) return false;
      sendStep(*v, a, steps);
      return true;
    };
    if (!online && !a.paused_offline) {
      a.paused_offline = true;
      v->halt();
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
      transition(a.mission, "paused",
                 "device link of " + vid + " lost" + (which.empty() ? "" : " (" + which + ")") + (why.empty() ? "" : ": " + why));
    } else if (online && a.paused_offline && !v->paused()) {
      a.paused_offline = false;
      if (!sendIfStillActive()) continue;  // cancelled meanwhile
      transition(a.mission, "active", "device link of " + vid + " back; resuming step " + std::to_string(a.step + 1));
    } else if (const auto snap = v->snapshot(); online && !a.paused_offline && (snap.state == "error") != a.paused_error) {
      // The vehicle stands in error (its loop keeps the goal): the mission says so, and goes on
      // once the error is cleared.
      a.paused_error = snap.state == "error";
      if (a.paused_error) {
        transition(a.mission, "paused", "vehicle " + vid + " in error: " + snap.error);
      } else {
        transition(a.mission, "active", "vehicle " + vid + " error cleared; resuming step " + std::to_string(a.step + 1));
      }
    } else if (!a.paused_offline && !a.paused_operator && !a.paused_error) {
      const auto r = v->goalResult();
      if (r.goal == a.goal && r.arrived) {
        if (a.step + 1 < steps.size()) {
          ++a.step;
          if (!sendIfStillActive()) continue;  // cancelled meanwhile
          transition(a.mission, "active",
                     "step " + std::to_string(a.step) + " reached; driving to step " + std::to_string(a.step + 1),
                     std::nullopt, static_cast<std::int64_t>(a.step));
        } else {
          transition(a.mission, "completed", "goal reached");
          finished = true;
        }
      } else if (r.goal == a.goal && r.failed) {
        transition(a.mission, "failed", r.reason.empty() ? "unreachable" : r.reason);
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

  // 2. Assignments: the queue by priority, deadline, age; the cheapest idle vehicle.
  std::vector<db::Mission> queued;
  {
    std::lock_guard lock(db_mutex_);
    queued = store_.list({std::string("queued"), std::nullopt, 1000, std::nullopt});
  }
  std::sort(queued.begin(), queued.end(), [](const db::Mission& a, const db::Mission& b) {
    if (a.priority != b.priority) return a.priority > b.priority;
    const auto da = a.deadline_ms.value_or(INT64_MAX), dl = b.deadline_ms.value_or(INT64_MAX);
    if (da != dl) return da < dl;
    return a.id < b.id;
  });
  for (const auto& m : queued) {
    const auto steps = decodeSteps(m.steps);
    if (steps.empty()) {
      transition(m.id, "failed", "the mission has no steps");
      continue;
    }
    const auto step = static_cast<std::size_t>(
        std::clamp<std::int64_t>(m.current_step, 0, static_cast<std::int64_t>(steps.size()) - 1));
    VehicleRuntime* best = nullptr;
    double best_cost = 0.0;
    for (auto* v : vehicles_) {
      if (m.requested_vehicle && *m.requested_vehicle != v->id()) continue;
      {
        std::lock_guard lock(mutex_);
        if (active_.count(v->id())) continue;
      }
      const auto snap = v->snapshot();
      if (snap.state != "idle" || !snap.localized) continue;
      const auto cost = v->pathCostTo(snap.pose, {steps[step].x, steps[step].y, steps[step].theta});
      if (!cost) continue;
      if (!best || *cost < best_cost) {
        best = v;
        best_cost = *cost;
      }
    }
    if (!best) continue;  // no idle vehicle now: stays queued
    Active a;
    a.mission = m.id;
    a.step = step;
    char why[160];
    std::snprintf(why, sizeof why, "assigned to %s (planned path %.1f m)", best->id().c_str(), best_cost);
    transition(m.id, "assigned", why, best->id());
    sendStep(*best, a, steps);
    {
      std::lock_guard lock(mutex_);
      active_[best->id()] = a;
    }
    transition(m.id, "active", "driving to step " + std::to_string(step + 1) + " of " + std::to_string(steps.size()));
  }
}

bool FleetManager::cancel(std::int64_t id, const std::string& reason) {
  std::optional<db::Mission> m;
  {
    std::lock_guard lock(db_mutex_);
    m = store_.get(id);
  }
  if (!m || db::isFinalState(m->state)) return false;
  // Written first: a database that refuses the write (a full disk) throws here, and the mission
  // stays what it was, driven on, instead of dropped by the fleet while the database keeps it.
  transition(id, "cancelled", reason);
  std::string driving;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [vid, a] : active_) {
      if (a.mission == id) driving = vid;
    }
    if (!driving.empty()) active_.erase(driving);
  }
  if (!driving.empty()) {
    if (auto* v = vehicle(driving)) v->halt();
  }
  return true;
}

std::string FleetManager::vehicleAction(const std::string& vid, const std::string& action, const std::string& who) {
  VehicleRuntime* v = vehicle(vid);
  if (!v) return "unknown vehicle";
  std::optional<std::int64_t> mission;
  {
    std::lock_guard lock(mutex_);
    if (active_.count(vid)) mission = active_[vid].mission;
  }
  if (action == "pause") {
    v->setPaused(true);
    if (mission) {
      {
        std::lock_guard lock(mutex_);
        active_[vid].paused_operator = true;
      }
      transition(*mission, "paused", "paused by " + who);
    }
  } else if (action == "resume") {
    v->setPaused(false);
    if (mission) {
      {
        std::lock_guard lock(mutex_);
        active_[vid].paused_operator = false;
      }
      transition(*mission, "active", "resumed by " + who);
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
  return "";
}

}  // namespace agv::server
