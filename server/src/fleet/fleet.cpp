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

// --- VehicleRuntime --------------------------------------------------------------------------------

VehicleRuntime::VehicleRuntime(std::string id, AgentConfig config) : id_(std::move(id)), config_(std::move(config)) {
  known_costs_ = planner::Inflator(config_.mapper.inflation, config_.map.resolution()).inflate(config_.map);
  snapshot_.id = id_;
  snapshot_.length_m = 2.0 * config_.vehicle_half_length_m;
  snapshot_.width_m = 2.0 * config_.vehicle_half_width_m;
}

VehicleRuntime::~VehicleRuntime() { stop(); }

void VehicleRuntime::start() {
  stopping_ = false;
  agent_ = std::make_unique<VehicleAgent>(config_);
  thread_ = std::thread([this] { run(); });
}

void VehicleRuntime::stop() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    reset_answered_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
  if (agent_) agent_->shutdown();
}

std::uint64_t VehicleRuntime::goTo(const planner::Pose2& goal) {
  std::lock_guard lock(mutex_);
  pending_goal_ = goal;
  pending_halt_ = false;
  result_ = GoalResult{++goal_seq_, false, false, {}};
  return goal_seq_;
}

void VehicleRuntime::halt() {
  std::lock_guard lock(mutex_);
  pending_goal_.reset();
  pending_halt_ = true;
  result_ = GoalResult{++goal_seq_, false, false, {}};
}

void VehicleRuntime::setPaused(bool paused) {
  std::lock_guard lock(mutex_);
  if (paused_ != paused) pause_changed_ = true;
  paused_ = paused;
}

bool VehicleRuntime::paused() const {
  std::lock_guard lock(mutex_);
  return paused_;
}

std::optional<std::string> VehicleRuntime::resetError() {
  std::unique_lock lock(mutex_);
  if (!thread_.joinable()) return "the vehicle's loop is not running";
  const int id = ++reset_requests_;
  if (!reset_answered_.wait_for(lock, std::chrono::seconds(3), [&] { return reset_done_ >= id || stopping_; })) {
    return "the vehicle's loop did not answer within 3 s";
  }
  return reset_refused_;
}

std::vector<planner::CellChange> VehicleRuntime::takeChanges() {
  std::lock_guard lock(mutex_);
  std::vector<planner::CellChange> out;
  out.swap(changes_);
  return out;
}

VehicleRuntime::GoalResult VehicleRuntime::goalResult() const {
  std::lock_guard lock(mutex_);
  return result_;
}

VehicleSnapshot VehicleRuntime::snapshot() const {
  std::lock_guard lock(mutex_);
  return snapshot_;
}

bool VehicleRuntime::online() const {
  std::lock_guard lock(mutex_);
  return snapshot_.state != "offline";
}

std::optional<double> VehicleRuntime::pathCostTo(const planner::Pose2& from, const planner::Pose2& goal) const {
  const auto a = known_costs_.worldToCell({from.x, from.y}), b = known_costs_.worldToCell({goal.x, goal.y});
  if (!a || !b) return std::nullopt;
  planner::PlannerOptions po;
  po.cost.cost_weight = config_.cost_weight;
  auto p = planner::makePlanner(planner::Algorithm::AStar, known_costs_, po);
  p->setGoal(*b);
  p->setStart(*a);
  const auto r = p->plan();
  if (!r.found()) return std::nullopt;
  double length = 0.0;
  for (std::size_t i = 1; i < r.world_path.size(); ++i) {
    length += std::hypot(r.world_path[i].x - r.world_path[i - 1].x, r.world_path[i].y - r.world_path[i - 1].y);
  }
  return length;
}

bool VehicleRuntime::freeOnMap(const planner::Pose2& p, std::string& why) const {
  const auto c = known_costs_.worldToCell({p.x, p.y});
  if (!c) {
    why = "outside the map";
    return false;
  }
  const auto cost = known_costs_.cost(*c);
  if (cost == planner::kLethalCost) {
    why = "inside an obstacle";
    return false;
  }
  if (cost == planner::kInscribedCost) {
    why = "too close to an obstacle for the vehicle";
    return false;
  }
  return true;
}

void VehicleRuntime::run() {
  VehicleAgent& agent = *agent_;
  std::optional<planner::Pose2> goal;  // the goal being driven (kept while paused)
  std::uint64_t seq = 0;
  bool paused = false;
  using WallClock = std::chrono::steady_clock;
  auto links_up_since = WallClock::now();  // when the last link went down: offline after a while
  bool links_ever_up = false;
  while (!stopping_) {
    int reset = 0;
    {
      std::lock_guard lock(mutex_);
      reset = reset_requests_ != reset_done_ ? reset_requests_ : 0;
    }
    if (reset != 0) {
      auto refused = agent.resetError();
      std::lock_guard lock(mutex_);
      if (!refused && result_.failed) result_ = GoalResult{result_.goal, false, false, {}};
      reset_refused_ = std::move(refused);
      reset_done_ = reset;
      reset_answered_.notify_all();
    }
    {
      std::lock_guard lock(mutex_);
      if (pending_halt_) {
        pending_halt_ = false;
        goal.reset();
        agent.clearGoal();
      }
      if (pending_goal_) {
        goal = pending_goal_;
        pending_goal_.reset();
        seq = goal_seq_;
        if (!paused_) agent.setGoal(*goal);
      }
      if (pause_changed_) {
        pause_changed_ = false;
        paused = paused_;
        if (paused) {
          agent.clearGoal();
        } else if (goal) {
          agent.setGoal(*goal);
        }
      }
    }
    agent.step(std::chrono::milliseconds(100));
    const auto loc = agent.localizationStatus();
    const std::optional<SimContacts> contacts = sim_probe_ ? std::optional(sim_probe_()) : std::nullopt;
    std::lock_guard lock(mutex_);
    VehicleSnapshot& s = snapshot_;
    s.pose = agent.pose();
    s.speed_m_s = agent.commandedSpeed();
    s.lms151 = std::string(devices::toString(agent.lms151Link()));
    s.nav200 = std::string(devices::toString(agent.nav200Link()));
    s.motor = std::string(devices::toString(agent.motorLink()));
    s.localized = loc.initialised;
    s.dead_reckoning = loc.dead_reckoning;
    s.position_sigma_m = loc.position_sigma_m;
    s.path = agent.plannedPath();
    const auto& ch = agent.lastChanges();
    if (changes_.size() < 200000) changes_.insert(changes_.end(), ch.begin(), ch.end());
    if (const auto& scan = agent.lastScan()) {
      s.scan.clear();
      const planner::Pose2 sp = agent.lastScanPose();
      const double mx = config_.mapper.mount_x_m;
      for (std::size_t i = 0; i < scan->ranges_m.size(); i += 4) {
        const double r = scan->ranges_m[i];
        if (!std::isfinite(r) || r <= 0.05) continue;
        const double a = sp.theta + scan->angle_min_rad + static_cast<double>(i) * scan->angle_increment_rad;
        s.scan.push_back({sp.x + mx * std::cos(sp.theta) + r * std::cos(a), sp.y + mx * std::sin(sp.theta) + r * std::sin(a)});
      }
    }
    s.replans = agent.replans();
    s.last_replan_us = agent.replanUs().empty() ? 0.0 : agent.replanUs().back();
    s.tracking_error_m = agent.trackingErrorM().empty() ? 0.0 : agent.trackingErrorM().back();
    s.tracking_max_m = agent.trackingMaxM();
    s.tracking_rms_m = agent.trackingRmsM();
    const bool links = agent.lms151Link() == devices::LinkState::Up && agent.nav200Link() == devices::LinkState::Up &&
                       agent.motorLink() == devices::LinkState::Up;
    const auto wall = WallClock::now();
    if (links && agent.scansReceived() > 0) {
      links_up_since = wall;
      links_ever_up = true;
    }
    s.error = agent.motorError();
    s.alarms = agent.alarms();
    s.sim = contacts;
    const bool no_progress = std::any_of(s.alarms.begin(), s.alarms.end(), [](const Alarm& a) { return a.code == "noProgress"; });
    if (!links_ever_up || std::chrono::duration<double>(wall - links_up_since).count() > offline_after_s_) {
      s.state = "offline";
    } else if (!s.error.empty()) {
      s.state = "error";
    } else if (paused) {
      s.state = "paused";
    } else if (agent.state() == AgentState::Blocked || no_progress) {
      s.state = "blocked";
    } else if (goal && (agent.state() == AgentState::Moving || agent.state() == AgentState::Localizing)) {
      s.state = "moving";
    } else {
      s.state = "idle";
    }
    if (goal && seq == goal_seq_ && !paused) {
      if (agent.state() == AgentState::Arrived && !result_.arrived) {
        result_.arrived = true;
        goal.reset();
        agent.clearGoal();
        s.state = "idle";
      } else if (agent.state() == AgentState::Failed && !result_.failed) {
        result_.failed = true;
        result_.reason = agent.failureReason();
        goal.reset();
        agent.clearGoal();
        s.state = "idle";
      }
    }
  }
}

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
