#include "agv/vehicle/runtime.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <tuple>
#include <cstdio>
#include <exception>
#include <nlohmann/json.hpp>
#include <utility>


namespace agv::server {

using json = nlohmann::json;

// --- VehicleRuntime --------------------------------------------------------------------------------

VehicleRuntime::VehicleRuntime(std::string id, AgentConfig config) : id_(std::move(id)), config_(std::move(config)) {
  snapshot_.id = id_;
  snapshot_.length_m = 2.0 * config_.vehicle_half_length_m;
  snapshot_.width_m = 2.0 * config_.vehicle_half_width_m;
}

VehicleRuntime::~VehicleRuntime() { stop(); }

void VehicleRuntime::start() {
  loop_.stop();
  agent_ = std::make_unique<VehicleAgent>(config_);
  loop_ = devices::io::Worker("vehicle " + id_, [this](std::stop_token stop) {
    try {
      run(stop);
    } catch (const std::exception& e) {  // the worker logs and counts it; the vehicle shows it
      std::lock_guard lock(mutex_);
      snapshot_.state = "offline";
      snapshot_.error = std::string("the vehicle's loop failed: ") + e.what();
      throw;
    }
  });
}

void VehicleRuntime::stop() {
  loop_.stop();  // also ends a resetError() waiting for the loop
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
  if (!loop_.running()) return "the vehicle's loop is not running";
  const int id = ++reset_requests_;
  const std::stop_token stop = loop_.stopToken();
  if (!reset_answered_.wait_for(lock, stop, std::chrono::seconds(3), [&] { return reset_done_ >= id; })) {
    if (stop.stop_requested()) return "the vehicle's loop stopped";
    return "the vehicle's loop did not answer within 3 s";
  }
  return reset_refused_;
}

std::optional<std::string> VehicleRuntime::setMap(const planner::OccupancyGrid& known) {
  std::unique_lock lock(mutex_);
  if (!loop_.running()) return "the vehicle's loop is not running";
  pending_map_ = known;
  const int id = ++map_requests_;
  const std::stop_token stop = loop_.stopToken();
  if (!reset_answered_.wait_for(lock, stop, std::chrono::seconds(3), [&] { return map_done_ >= id; })) {
    if (stop.stop_requested()) return "the vehicle's loop stopped";
    return "the vehicle's loop did not answer within 3 s";
  }
  return std::nullopt;
}

void VehicleRuntime::setListener(std::function<void()> listener) {
  std::lock_guard lock(mutex_);
  listener_ = std::move(listener);
}

void VehicleRuntime::notifyLocked() {
  if (listener_) listener_();
}

std::vector<planner::CellChange> VehicleRuntime::takeChanges() {
  std::lock_guard lock(mutex_);
  std::vector<planner::CellChange> out;
  out.swap(changes_);
  return out;
}

GoalResult VehicleRuntime::goalResult() const {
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

void VehicleRuntime::startStepped() {
  loop_.stop();
  agent_ = std::make_unique<VehicleAgent>(config_);
  stepped_ = true;
}

double VehicleRuntime::loopSeconds() const {
  if (config_.clock) return config_.clock();
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void VehicleRuntime::setTraffic(std::optional<planner::Point2> stop_at, std::vector<planner::IgnoredBox> others,
                                std::vector<planner::Cell> obstacles) {
  std::lock_guard lock(mutex_);
  traffic_stop_ = stop_at;
  fleet_bodies_ = std::move(others);
  traffic_obstacles_ = std::move(obstacles);
  traffic_changed_ = true;
}

void VehicleRuntime::run(const std::stop_token& stop) {
  while (!stop.stop_requested()) cycle(std::chrono::milliseconds(100), std::chrono::milliseconds(0));
}

void VehicleRuntime::cycle(std::chrono::milliseconds scan_wait, std::chrono::milliseconds fix_wait) {
  VehicleAgent& agent = *agent_;
  Loop& L = loop_state_;
  if (L.links_up_since < 0) L.links_up_since = loopSeconds();
  {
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
      // A new map (an activated one): the planner and the mapper start again from it, the goal goes.
      std::optional<planner::OccupancyGrid> map;
      int map_id = 0;
      {
        std::lock_guard lock(mutex_);
        if (pending_map_) {
          map = std::exchange(pending_map_, std::nullopt);
          map_id = map_requests_;
        }
      }
      if (map) {
        agent.setMap(std::move(*map));
        L.goal.reset();
        std::lock_guard lock(mutex_);
        result_ = GoalResult{result_.goal, false, false, {}};
        map_done_ = map_id;
        reset_answered_.notify_all();
      }
    }
    {
      std::lock_guard lock(mutex_);
      if (pending_halt_) {
        pending_halt_ = false;
        L.goal.reset();
        agent.clearGoal();
      }
      if (pending_goal_) {
        L.goal = pending_goal_;
        pending_goal_.reset();
        L.seq = goal_seq_;
        if (!paused_) agent.setGoal(*L.goal);
      }
      if (pause_changed_) {
        pause_changed_ = false;
        L.paused = paused_;
        if (L.paused) {
          agent.clearGoal();
        } else if (L.goal) {
          agent.setGoal(*L.goal);
        }
      }
      if (traffic_changed_) {
        traffic_changed_ = false;
        agent.setTrafficStop(traffic_stop_);
        agent.setFleetBodies(fleet_bodies_);
        agent.setTrafficObstacles(traffic_obstacles_);
      }
    }
    agent.step(scan_wait, fix_wait);
    const auto loc = agent.localizationStatus();
    const std::optional<SimContacts> contacts = sim_probe_ ? std::optional(sim_probe_()) : std::nullopt;
    // Percentiles sort the window: once a second at 25 Hz, outside the lock.
    std::optional<std::pair<double, double>> s2c;
    if (++L.cycles % 25 == 1) s2c = std::pair{agent.scanToCommandUs().p50(), agent.scanToCommandUs().p99()};
    std::lock_guard lock(mutex_);
    VehicleSnapshot& s = snapshot_;
    const std::string state_before = s.state;
    const bool ended_before = result_.arrived || result_.failed;
    s.pose = agent.pose();
    s.speed_m_s = agent.commandedSpeed();
    s.lms151 = std::string(devices::toString(agent.lms151Link()));
    s.nav200 = std::string(devices::toString(agent.nav200Link()));
    s.motor = std::string(devices::toString(agent.motorLink()));
    s.localized = loc.initialised;
    s.dead_reckoning = loc.dead_reckoning;
    s.position_sigma_m = loc.position_sigma_m;
    s.path = agent.plannedPath();
    s.held_by_traffic = agent.heldByTraffic();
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
    if (s2c) {
      std::tie(s.scan_to_command_p50_us, s.scan_to_command_p99_us) = *s2c;
      s.scan_to_command_samples = agent.scanToCommandUs().total();
    }
    s.last_replan_us = agent.replanUs().empty() ? 0.0 : agent.replanUs().back();
    s.tracking_error_m = agent.trackingErrorM().empty() ? 0.0 : agent.trackingErrorM().back();
    s.tracking_max_m = agent.trackingMaxM();
    s.tracking_rms_m = agent.trackingRmsM();
    const bool links = agent.lms151Link() == devices::LinkState::Up && agent.nav200Link() == devices::LinkState::Up &&
                       agent.motorLink() == devices::LinkState::Up;
    const double wall = loopSeconds();
    if (links && agent.scansReceived() > 0) {
      L.links_up_since = wall;
      L.links_ever_up = true;
    }
    s.error = agent.motorError();
    s.alarms = agent.alarms();
    s.sim = contacts;
    const bool no_progress = std::any_of(s.alarms.begin(), s.alarms.end(), [](const Alarm& a) { return a.code == "noProgress"; });
    if (!L.links_ever_up || wall - L.links_up_since > offline_after_s_) {
      s.state = "offline";
    } else if (!s.error.empty()) {
      s.state = "error";
    } else if (L.paused) {
      s.state = "paused";
    } else if (agent.state() == AgentState::Blocked || no_progress) {
      s.state = "blocked";
    } else if (L.goal && (agent.state() == AgentState::Moving || agent.state() == AgentState::Localizing)) {
      s.state = "moving";
    } else {
      s.state = "idle";
    }
    if (L.goal && L.seq == goal_seq_ && !L.paused) {
      if (agent.state() == AgentState::Arrived && !result_.arrived) {
        result_.arrived = true;
        L.goal.reset();
        agent.clearGoal();
        s.state = "idle";
      } else if (agent.state() == AgentState::Failed && !result_.failed) {
        result_.failed = true;
        result_.reason = agent.failureReason();
        L.goal.reset();
        agent.clearGoal();
        s.state = "idle";
      }
    }
    if (s.state != state_before || (result_.arrived || result_.failed) != ended_before) notifyLocked();
  }
}

}  // namespace agv::server
