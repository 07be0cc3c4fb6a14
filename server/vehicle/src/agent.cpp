#include "agv/vehicle/agent.hpp"

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <limits>
#include <utility>

#include "agv/planner/path_join.hpp"

namespace agv::server {

using WallClock = std::chrono::steady_clock;
using planner::PlanStatus;

std::string_view toString(AgentState s) {
  switch (s) {
    case AgentState::Idle: return "idle";
    case AgentState::Localizing: return "localizing";
    case AgentState::Moving: return "moving";
    case AgentState::Blocked: return "blocked";
    case AgentState::Arrived: return "arrived";
    case AgentState::Failed: return "failed";
  }
  return "unknown";
}

VehicleAgent::VehicleAgent(AgentConfig config)
    : config_(std::move(config)),
      io_(config_.lms151, config_.nav200, config_.motor, config_.threaded_io),
      localization_(config_.localization),
      mapper_(config_.map, config_.mapper),
      follower_(config_.follower) {
  started_ = WallClock::now();
  restart();
}

VehicleAgent::~VehicleAgent() { shutdown(); }

double VehicleAgent::now() const {
  if (config_.clock) return config_.clock();
  return std::chrono::duration<double>(WallClock::now() - started_).count();
}

void VehicleAgent::restart() {
  localization_ = planner::Localization(config_.localization);
  startFromMap();
  have_odometry_ = false;
  last_step_s_ = -1.0;
  forgot_ = false;
  replans_ = plans_from_scratch_ = emergency_stops_ = 0;
  replan_us_.clear();
  scan_to_command_us_.clear();
  tracking_error_m_.clear();
  last_scan_s_ = last_feedback_s_ = last_fix_s_ = -1.0;
  had_feedback_ = false;
  dead_reckoned_m_ = dead_reckoned_s_ = longest_dead_reckoning_m_ = 0.0;
  alarms_.clear();
  held_by_.clear();
  motor_error_.clear();
  progress_since_s_ = -1.0;
}

void VehicleAgent::startFromMap() {
  mapper_ = planner::ScanMapper(config_.map, config_.mapper);
  impasse_cells_.clear();
  resetPlanner();
  follower_ = planner::PathFollower(config_.follower);
  goal_.reset();
  state_ = AgentState::Idle;
  failure_.clear();
  blocked_since_s_ = -1.0;
}

void VehicleAgent::setMap(planner::OccupancyGrid known) {
  config_.map = std::move(known);
  startFromMap();
  log("map: a new map of " + std::to_string(config_.map.width()) + " x " + std::to_string(config_.map.height()) + " cells");
}

void VehicleAgent::resetPlanner() {
  planner::PlannerOptions po;
  po.cost.cost_weight = config_.cost_weight;
  po.cost.unknown_is_free = true;
  po.replanning = true;  // it re-plans with every scan: no allocation at the first re-plan
  planner_ = planner::makePlanner(config_.algorithm, mapper_.costs(), po);
  std::vector<planner::CellChange> overlay;
  for (const auto& c : traffic_cells_) overlay.push_back({c, planner::kLethalCost});
  for (const auto& c : impasse_cells_) overlay.push_back({c, planner::kLethalCost});
  if (!overlay.empty()) planner_->updateCells(overlay);
}

void VehicleAgent::setTrafficObstacles(std::vector<planner::Cell> cells) {
  const auto less = [](const planner::Cell& a, const planner::Cell& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; };
  std::sort(cells.begin(), cells.end(), less);
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  std::erase_if(cells, [&](const planner::Cell& c) { return !mapper_.costs().inBounds(c); });
  if (cells == traffic_cells_) return;
  std::vector<planner::CellChange> changes;
  for (const auto& c : traffic_cells_) {
    if (std::binary_search(cells.begin(), cells.end(), c, less)) continue;
    const bool impasse = std::binary_search(impasse_cells_.begin(), impasse_cells_.end(), c, less);
    changes.push_back({c, impasse ? planner::kLethalCost : mapper_.costs().cost(c)});
  }
  for (const auto& c : cells) {
    if (!std::binary_search(traffic_cells_.begin(), traffic_cells_.end(), c, less)) changes.push_back({c, planner::kLethalCost});
  }
  traffic_cells_ = std::move(cells);
  if (planner_ && !changes.empty()) {
    planner_->updateCells(changes);
    traffic_cells_changed_ = true;
  }
}

std::vector<planner::CellChange> VehicleAgent::forPlanner(std::vector<planner::CellChange> changes) const {
  // Cells traffic control holds as obstacles stay so for the planner, whatever the map says.
  for (auto& ch : changes) {
    if (trafficCell(ch.cell)) ch.cost = planner::kLethalCost;
  }
  return changes;
}

bool VehicleAgent::trafficCell(const planner::Cell& c) const {
  const auto less = [](const planner::Cell& a, const planner::Cell& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; };
  return std::binary_search(traffic_cells_.begin(), traffic_cells_.end(), c, less) ||
         std::binary_search(impasse_cells_.begin(), impasse_cells_.end(), c, less);
}

void VehicleAgent::markImpasse(const planner::Pose2& p) {
  const auto& path = follower_.path();
  if (path.size() < 2 || !goal_) return;
  const auto less = [](const planner::Cell& a, const planner::Cell& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; };
  const planner::OccupancyGrid& g = mapper_.costs();
  const auto own = g.worldToCell({p.x, p.y});
  const auto goal = g.worldToCell({goal_->x, goal_->y});
  // From a cell beyond the vehicle's own to 1.5 m on, and never the goal's cell or its neighbours
  // (a goal in a tight spot stays reachable: the goal then fails, as it would have).
  const planner::PathProjection at = planner::projectOnPath(path, {p.x, p.y});
  double along = 0.0;
  std::vector<planner::Cell> cells;
  for (std::size_t k = at.segment + 1; k < path.size(); ++k) {
    along += std::hypot(path[k].x - path[k - 1].x, path[k].y - path[k - 1].y);
    if (along > 1.5) break;
    const auto c = g.worldToCell(path[k]);
    if (!c || along < 0.3 || (own && *c == *own)) continue;
    if (goal && std::abs(c->x - goal->x) <= 1 && std::abs(c->y - goal->y) <= 1) continue;
    cells.push_back(*c);
  }
  std::sort(cells.begin(), cells.end(), less);
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  std::vector<planner::CellChange> changes;
  for (const auto& c : cells) {
    if (std::binary_search(impasse_cells_.begin(), impasse_cells_.end(), c, less)) continue;
    changes.push_back({c, planner::kLethalCost});
  }
  if (changes.empty() || !own) return;
  // Only where a way round is left: else the goal would fail for want of a path, where driving
  // on may still get through.
  planner_->updateCells(changes);
  planner_->setStart(*own);
  if (!planner_->plan().found()) {
    for (auto& ch : changes) ch.cost = trafficCell(ch.cell) ? planner::kLethalCost : g.cost(ch.cell);
    planner_->updateCells(changes);
    log("escape: no way round the way ahead");
    return;
  }
  impasse_cells_.insert(impasse_cells_.end(), cells.begin(), cells.end());
  std::sort(impasse_cells_.begin(), impasse_cells_.end(), less);
  impasse_cells_.erase(std::unique(impasse_cells_.begin(), impasse_cells_.end()), impasse_cells_.end());
  follower_ = planner::PathFollower(config_.follower);
  planned_since_goal_ = false;
  log("escape: " + std::to_string(changes.size()) + " cells of the way ahead taken as impassable; re-planning round them");
}

bool VehicleAgent::linksUp() const {
  return lms151Link() == devices::LinkState::Up && nav200Link() == devices::LinkState::Up &&
         motorLink() == devices::LinkState::Up && scans_received_ > 0;
}

void VehicleAgent::command(double left_m_s, double right_m_s) {
  io_.command(left_m_s, right_m_s);
  if (left_m_s != 0.0 || right_m_s != 0.0) last_drive_command_s_ = now();
}

void VehicleAgent::log(const std::string& line) const {
  if (config_.log) config_.log(line);
}

void VehicleAgent::setGoal(const planner::Pose2& goal) {
  goal_ = goal;
  // A new goal: the last one's impasse is the map's again (unless traffic control holds it).
  if (!impasse_cells_.empty()) {
    std::vector<planner::CellChange> back;
    const std::vector<planner::Cell> cells = std::exchange(impasse_cells_, {});
    for (const planner::Cell& c : cells) {
      if (!trafficCell(c)) back.push_back(planner::CellChange{c, mapper_.costs().cost(c)});
    }
    if (planner_ && !back.empty()) planner_->updateCells(back);
  }
  tracking_error_m_.clear();
  failure_.clear();
  state_ = AgentState::Localizing;
  const auto cell = mapper_.costs().worldToCell({goal.x, goal.y});
  if (!cell) {
    state_ = AgentState::Failed;
    failure_ = "goal outside the map";
    return;
  }
  planner_->setGoal(*cell);
  // Under way, the vehicle is stopped (at the board's deceleration) and drives the new goal's
  // path from where it comes to stand: planned from where it was told, it begins behind it.
  // Under way is the follower driving, or the wheels still rolling out (halted just before, as a
  // cancel or a yield halts it, or backing off).
  settling_ = (follower_.hasPath() && std::abs(follower_.speed()) > 0.05) || wheel_speed_m_s_ > 0.05;
  follower_ = planner::PathFollower(config_.follower);
  planned_since_goal_ = false;
  blocked_episodes_ = 0;
  backing_ = false;
  backoffs_ = 0;
  last_turn_back_s_ = -1.0;
  estop_since_s_ = -1.0;
  blocked_since_s_ = -1.0;
  goal_set_s_ = now();
  progress_since_s_ = -1.0;
  escapes_ = 0;
  escape_wait_until_s_ = -1.0;
}

void VehicleAgent::clearGoal() {
  goal_.reset();
  follower_ = planner::PathFollower(config_.follower);
  state_ = AgentState::Idle;
  failure_.clear();
  backing_ = false;
  progress_since_s_ = -1.0;
  command(0.0, 0.0);
}

namespace {

planner::RangeScan rangeScan(const devices::sick::LaserScan& scan) {
  return {scan.ranges_m, scan.angle_min_rad, scan.angle_increment_rad};
}

}  // namespace

double VehicleAgent::obstacleAhead(const devices::sick::LaserScan& scan, const planner::Pose2& pose) const {
  // The nearest echo in the corridor the vehicle sweeps, along the planned path and at the bumper.
  return planner::obstacleAheadM(rangeScan(scan), pose, follower_.path(), footprint(), config_.mapper.mount_x_m,
                                 config_.follower.slow_distance_m + 1.0);
}

VehicleAgent::TrafficRoom VehicleAgent::trafficRoom(const planner::Pose2& p) {
  TrafficRoom out;
  if (!traffic_stop_) {
    traffic_room_last_.reset();
    return out;
  }
  const auto& path = follower_.path();
  const planner::Point2 at{p.x, p.y};
  // What the vehicle has driven since the room was last measured on its path.
  if (traffic_room_last_) traffic_room_last_->driven_m += std::hypot(at.x - traffic_room_last_->at.x, at.y - traffic_room_last_->at.y);
  if (traffic_room_last_) traffic_room_last_->at = at;
  if (path.size() >= 2) {
    const planner::PathProjection here = projectOnPath(path, at);
    const planner::PathProjection stop = projectOnPath(path, *traffic_stop_, here.segment);
    if (stop.distance_m <= 0.3) {
      out.room_m = std::max(0.0, stop.along_m - here.along_m);
      traffic_room_last_ = LastRoom{out.room_m, 0.0, at};
      return out;
    }
  }
  // A stop point off the path being driven (re-planned since traffic control saw it, a person
  // in the way): what was left of the last room measured on a path, less what was driven since,
  // until the next round places the stop point on the new path; none without one.
  out.off_path = true;
  out.room_m = traffic_room_last_ ? std::max(0.0, traffic_room_last_->room_m - traffic_room_last_->driven_m) : 0.0;
  return out;
}

bool VehicleAgent::rearIsClear(const planner::Pose2& p) const {
  // Nothing in the map within the strip the footprint sweeps when reversing 0.35 m.
  return planner::rearClear(mapper_.obstacles(), p, footprint(), 0.35);
}

bool VehicleAgent::turnIsClear(const devices::sick::LaserScan& scan) const {
  // The circle the footprint sweeps turning on the spot: the scan in front, the map behind.
  return planner::turnSweepClear(rangeScan(scan), mapper_.obstacles(), pose(), footprint(), config_.mapper.mount_x_m);
}

void VehicleAgent::replacePlan(const planner::PlanResult& r, bool first) {
  blocked_since_s_ = -1.0;
  forgot_ = false;
  // A path still clear of what was found since is kept: swapping the path under a moving
  // vehicle for an equally good one makes it swerve. (D* Lite has re-planned all the same; its
  // path is taken as soon as the one being driven comes near an obstacle.)
  const planner::Pose2 p = pose();
  double blocked_ahead_m = 0.0;  // how far along the driven path its first blocked cell lies
  if (!first && follower_.hasPath() && !follower_.braking()) {
    planner::WayAhead ahead =
        planner::wayAheadClear(mapper_.costs(), follower_.path(), {p.x, p.y}, config_.keep_path_below_cost);
    // Nor is a path kept that leads over a cell traffic control holds as an obstacle.
    if (ahead.clear && !traffic_cells_.empty()) {
      for (const auto& q : follower_.path()) {
        const auto cell = mapper_.costs().worldToCell(q);
        if (cell && trafficCell(*cell)) {
          ahead.clear = false;
          break;
        }
      }
    }
    blocked_ahead_m = ahead.blocked_ahead_m;
    if (ahead.clear) {
      state_ = AgentState::Moving;
      return;
    }
  }
  // The grid path from where the vehicle is to the goal itself, without the corners within its
  // own cell (planner::pathFromPose).
  auto path = planner::pathFromPose(p, r.world_path, {goal_->x, goal_->y}, mapper_.costs().resolution() * 1.2);
  if (!first) {
    // A moving vehicle cannot leave sideways: it joins the new path along a curve from its
    // heading that it can drive at its speed and that keeps clear of obstacles, or, if there is
    // none (the new path turns back or sharply), it brakes along the path it is on and takes the
    // new one from where it stops.
    planner::JoinOptions join;
    join.max_yaw_rate_rad_s = config_.follower.max_yaw_rate_rad_s;
    join.max_lateral_accel_m_s2 = config_.follower.max_lateral_accel_m_s2;
    planner::JoinResult joined = planner::joinPath(p, follower_.speed(), std::move(path), mapper_.costs(), join);
    if (joined.kind == planner::JoinKind::None) {
      // Having just turned back, turning back again for a blockage far ahead (a person
      // crossing there, who will have walked on) makes a vehicle swing between two ways
      // round: for a while the path is kept until the blockage comes within
      // `turn_back_horizon_m`.
      const double t = now();
      if (blocked_ahead_m > config_.turn_back_horizon_m && last_turn_back_s_ >= 0 &&
          t - last_turn_back_s_ < config_.turn_back_hold_s) {
        state_ = AgentState::Moving;
        return;
      }
      last_turn_back_s_ = t;
      follower_.brake();
      state_ = AgentState::Moving;
      return;
    }
    path = std::move(joined.path);
  }
  if (first) {
    follower_.setPath(std::move(path), goal_->theta);
  } else {
    follower_.replacePath(std::move(path));
  }
  state_ = AgentState::Moving;
}

void VehicleAgent::plan(bool changed) {
  const auto here = mapper_.costs().worldToCellClamped({pose().x, pose().y});
  planner_->setStart(here);
  const bool first = !planned_since_goal_;
  planned_since_goal_ = true;
  if (!changed && follower_.hasPath() && state_ == AgentState::Moving) return;
  const auto t0 = WallClock::now();
  planner::PlanResult r = planner_->plan();
  last_status_ = r.status;
  if (r.status == PlanStatus::StartBlocked && blocked_since_s_ >= 0 && now() - blocked_since_s_ > 1.0 &&
      !rearIsClear(pose())) {
    // Its own cell inside an obstacle's zone and no room to reverse: leave forwards, by the
    // cheapest passable cell ahead (within 35 degrees of the heading, so without turning first).
    if (const auto best = planner::escapeCell(mapper_.costs(), here, pose(), 2, 0.6)) {
      planner_->setStart(*best);
      r = planner_->plan();
      last_status_ = r.status;
    }
  }
  const double us = std::chrono::duration<double, std::micro>(WallClock::now() - t0).count();
  if (first) {
    ++plans_from_scratch_;
  } else {
    ++replans_;
    replan_us_.add(us);
  }
  if (r.found()) {
    replacePlan(r, !follower_.hasPath());
    return;
  }
  // No path now: stop and wait (a moving obstacle may clear), give up after the timeout.
  const double t = now();
  if (blocked_since_s_ < 0) {
    blocked_since_s_ = t;
    ++blocked_episodes_;
  }
  // Blocked again and again with paths in between that lead nowhere (obstacles that had moved in
  // forgotten out of view and found again): the goal is unreachable all the same.
  if (blocked_episodes_ > config_.max_blocked_episodes) {
    state_ = AgentState::Failed;
    follower_.stop();
    failure_ = "goal unreachable: blocked " + std::to_string(blocked_episodes_) + " times on the way (" +
               std::string(planner::toString(r.status)) + ")";
    return;
  }
  // Obstacles that moved in (a person who crossed) and are out of view now may be gone: after a
  // while forget those not seen for a second and try again. What was there when first seen (a
  // wall round the goal) is kept.
  if (t - blocked_since_s_ > 2.0 && !forgot_) {
    forgot_ = true;
    const auto changes = mapper_.forgetStale(25);
    if (!changes.empty()) {
      planner_->updateCells(forPlanner(changes));
      const planner::PlanResult retry = planner_->plan();
      ++replans_;
      if (retry.found()) {
        replacePlan(retry, !follower_.hasPath());
        return;
      }
    }
  }
  state_ = AgentState::Blocked;
  follower_.stop();
  if (t - blocked_since_s_ > config_.blocked_timeout_s) {
    state_ = AgentState::Failed;
    failure_ = "goal unreachable: " + std::string(planner::toString(r.status)) + " for " +
               std::to_string(static_cast<int>(config_.blocked_timeout_s)) + " s";
  }
}

void VehicleAgent::readMotor(double t) {
  const auto m = io_.takeFeedback();
  if (!m) return;
  // A wheel that moved further than it can since the last reading: the board's encoder counts
  // were reset (a power cycle, a restarted emulator) or wrapped; that reading starts the
  // odometry again instead of moving the estimate.
  const double dl = m->left_distance_m - last_left_, dr = m->right_distance_m - last_right_;
  const double plausible = 2.0 * config_.follower.max_speed_m_s * std::max(0.1, t - last_odometry_s_) + 0.05;
  if (have_odometry_ && (std::abs(dl) > plausible || std::abs(dr) > plausible)) have_odometry_ = false;
  if (m->connection != motor_connection_) have_odometry_ = false;  // a reconnect starts the distances again
  motor_connection_ = m->connection;
  if (have_odometry_) {
    localization_.predict(dl, dr, t);
    // Odometry drifts with the wheels' travel (slip, turning), not with time standing: the
    // bridging bounds count distance, and time while moving.
    dead_reckoned_m_ += std::abs(dl + dr) / 2.0;
    if (std::abs(dl) + std::abs(dr) > 1e-4) dead_reckoned_s_ += std::max(0.0, t - last_odometry_s_);
  }
  last_odometry_s_ = t;
  wheel_speed_m_s_ = std::max(std::abs(m->left_speed_m_s), std::abs(m->right_speed_m_s));
  last_left_ = m->left_distance_m;
  last_right_ = m->right_distance_m;
  have_odometry_ = true;
  // When the board answered, on the loop's clock (threaded: the reading's own time stamp).
  last_feedback_s_ = config_.threaded_io && !config_.clock
                         ? std::chrono::duration<double>(m->received - started_).count()
                         : t;
  had_feedback_ = true;
  if (!m->faults.empty() && motor_fault_.empty()) {
    for (const auto& f : m->faults) motor_fault_ += (motor_fault_.empty() ? "" : ", ") + f;
    log("motor: the board reports " + motor_fault_ + ": stop; error until resetError");
  }
}

void VehicleAgent::readFix(double t, bool scan_arrived, std::chrono::milliseconds fix_wait) {
  // Threaded: whatever fix came. Synchronous (lockstep): every N-th scan, waited for.
  const bool due = config_.threaded_io || config_.fix_every_n_scans <= 0 ||
                   (scan_arrived && scans_received_ % static_cast<std::uint64_t>(config_.fix_every_n_scans) == 0);
  if (!due) return;
  const auto fix = io_.takeFix(config_.threaded_io ? std::chrono::milliseconds(0) : fix_wait);
  if (!fix || !fix->valid) return;
  localization_.correct({fix->x_m, fix->y_m, fix->heading_rad}, t);
  if (last_fix_s_ >= 0 && t - last_fix_s_ > config_.faults.dead_reckoning_slow_after_s) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "nav200: fix back after %.1f s (%.2f m dead reckoned, %.1f s of it moving)", t - last_fix_s_,
                  dead_reckoned_m_, dead_reckoned_s_);
    log(buf);
  }
  longest_dead_reckoning_m_ = std::max(longest_dead_reckoning_m_, dead_reckoned_m_);
  last_fix_s_ = t;
  dead_reckoned_m_ = 0.0;
  dead_reckoned_s_ = 0.0;
}

void VehicleAgent::watchLinks() {
  // Every link change, with the device and the driver's reason.
  const LinkReport now_links[3] = {io_.lms151(), io_.nav200(), io_.motor()};
  static constexpr const char* kNames[3] = {"lms151", "nav200", "motor"};
  for (int i = 0; i < 3; ++i) {
    if (now_links[i].state == last_links_[i]) continue;
    std::string line = std::string(kNames[i]) + ": link " + std::string(devices::toString(last_links_[i])) + " -> " +
                       std::string(devices::toString(now_links[i].state));
    if (now_links[i].state != devices::LinkState::Up && !now_links[i].error.empty()) line += ": " + now_links[i].error;
    log(line);
    last_links_[i] = now_links[i].state;
  }
}

bool VehicleAgent::applyFaultPolicy(double t) {
  std::vector<Alarm> alarms;
  const auto since = [&](const std::string& code) {
    for (const auto& a : alarms_) {
      if (a.code == code) return a.since_s;
    }
    return t;
  };
  const auto raise = [&](const char* code, const char* device, std::string message) {
    alarms.push_back({code, device, std::move(message), since(code)});
  };
  const auto ms = [](double s) { return std::to_string(static_cast<long>(std::lround(s * 1000.0))) + " ms"; };
  const double period = scanPeriodS();
  const bool driving = goal_ && (state_ == AgentState::Moving || state_ == AgentState::Blocked || state_ == AgentState::Localizing);

  // Laser: no scan for two periods (none yet is not a fault: the link is coming up).
  const double laser_gap = last_scan_s_ < 0 ? -1.0 : t - last_scan_s_;
  if (last_scan_s_ >= 0 && laser_gap >= config_.faults.laser_stale_periods * period - 1e-6) {
    const LinkReport l = io_.lms151();
    raise("laserLost", "lms151", "no scan for " + ms(laser_gap) + (l.error.empty() ? "" : " (" + l.error + ")"));
  }
  // Motor board: silent for two periods (uncontrolled), or reporting a fault (latched).
  motor_error_.clear();
  if (had_feedback_ && t - last_feedback_s_ >= config_.faults.motor_stale_periods * period - 1e-6) {
    const LinkReport l = io_.motor();
    motor_error_ = "motor board: no feedback for " + ms(t - last_feedback_s_) + (l.error.empty() ? "" : " (" + l.error + ")");
    raise("motorSilent", "motor", motor_error_);
  }
  if (!motor_fault_.empty()) {
    const std::string fault = "motor board fault: " + motor_fault_;
    motor_error_ = motor_error_.empty() ? fault : motor_error_ + "; " + fault;
    raise("motorFault", "motor", fault);
  }
  // Positioning: a gap bridged by odometry within bounds, slower after a while; beyond, stop.
  const auto loc = localization_.status(t);
  const double fix_gap = last_fix_s_ < 0 ? 0.0 : t - last_fix_s_;
  follower_.setSpeedLimit(std::numeric_limits<double>::infinity());
  if (loc.initialised && last_fix_s_ >= 0 && driving) {
    if (dead_reckoned_s_ > config_.faults.dead_reckoning_max_s || dead_reckoned_m_ > config_.faults.dead_reckoning_max_m) {
      const LinkReport l = io_.nav200();
      char buf[96];
      std::snprintf(buf, sizeof buf, "no position fix for %.1f s, %.2f m dead reckoned (%.1f s moving)", fix_gap, dead_reckoned_m_,
                    dead_reckoned_s_);
      raise("positionLost", "nav200", std::string(buf) + (l.error.empty() ? "" : " (" + l.error + ")"));
    } else if (fix_gap > config_.faults.dead_reckoning_slow_after_s && dead_reckoned_m_ > 0.0) {
      follower_.setSpeedLimit(config_.faults.dead_reckoning_speed_m_s);
      char buf[96];
      std::snprintf(buf, sizeof buf, "dead reckoning for %.1f s (%.2f m), at most %.1f m/s", fix_gap, dead_reckoned_m_,
                    config_.faults.dead_reckoning_speed_m_s);
      raise("deadReckoning", "nav200", buf);
    }
  }
  // The progress watchdog's alarm is kept by watchProgress().
  for (const auto& a : alarms_) {
    if (a.code == "noProgress") alarms.push_back(a);
  }
  alarms_ = std::move(alarms);

  std::string held;
  for (const auto& a : alarms_) {
    if (a.code != "deadReckoning" && a.code != "noProgress" && held.empty()) held = a.code;
  }
  if (held != held_by_) {
    if (!held.empty()) {
      for (const auto& a : alarms_) {
        if (a.code == held) log(a.device + ": " + a.message + ": stop");
      }
    } else {
      log(held_by_ + " cleared: " + (goal_ ? "resuming" : "ready"));
    }
    held_by_ = held;
  }
  if (held.empty()) return false;
  if (held == "positionLost" && io_.nav200().state == devices::LinkState::Up) {
    const double lost_for = t - since("positionLost");
    if (lost_for > config_.faults.position_lost_fail_s && state_ != AgentState::Failed) {
      state_ = AgentState::Failed;
      char buf[128];
      std::snprintf(buf, sizeof buf, "goal unreachable: no position fix for %.0f s with the NAV200 answering (too few reflectors in view?)",
                    fix_gap);
      failure_ = buf;
      log(failure_);
    }
  }
  // Held: zero at once (the board brakes at its deceleration limit), the goal kept.
  follower_.stop();
  command(0.0, 0.0);
  progress_since_s_ = -1.0;  // a device fault is not the vehicle's lack of progress
  return true;
}

bool VehicleAgent::watchProgress(double t, const planner::Pose2& p) {
  const FaultPolicy& f = config_.faults;
  if (progress_since_s_ < 0 || std::hypot(p.x - progress_anchor_.x, p.y - progress_anchor_.y) >= f.progress_radius_m) {
    progress_anchor_ = p;
    progress_since_s_ = t;
    replans_at_anchor_ = replans_;
    escapes_ = 0;
    std::erase_if(alarms_, [](const Alarm& a) { return a.code == "noProgress"; });
    return false;
  }
  const double stuck = t - progress_since_s_;
  if (stuck < f.progress_alarm_s) return false;
  char why[160];
  std::snprintf(why, sizeof why, "no progress for %.0f s (within %.1f m, %llu re-plans, state %s)", stuck, f.progress_radius_m,
                static_cast<unsigned long long>(replans_ - replans_at_anchor_), std::string(toString(state_)).c_str());
  if (stuck >= f.progress_fail_s) {
    state_ = AgentState::Failed;
    follower_.stop();
    command(0.0, 0.0);
    failure_ = std::string("goal unreachable: ") + why;
    log(failure_);
    std::erase_if(alarms_, [](const Alarm& a) { return a.code == "noProgress"; });
    return true;
  }
  bool found = false;
  for (auto& a : alarms_) {
    if (a.code == "noProgress") {
      a.message = why;
      found = true;
    }
  }
  if (!found) {
    alarms_.push_back({"noProgress", "", why, t});
    log(std::string("blocked: ") + why + ": escaping");
  }
  // A bounded escape, one stage every escape_stage_s: wait standing (what crosses may pass),
  // back off, re-plan from scratch with what was sensed long ago forgotten; then drive on (or
  // stand) until the limit.
  if (t < escape_wait_until_s_) {
    if (escapes_ == 1) {
      follower_.stop();
      command(0.0, 0.0);
      return true;
    }
    return false;
  }
  const int stage = escapes_++;
  escape_wait_until_s_ = t + f.escape_stage_s;
  if (stage == 0) {
    follower_.stop();
    command(0.0, 0.0);
    return true;
  }
  if (stage == 1 && rearIsClear(p)) {
    backing_ = true;
    backing_from_ = p;
    backing_since_s_ = t;
    follower_.stop();
    command(-0.1, -0.1);
    return true;
  }
  if (stage == 2) {
    markImpasse(p);           // while the path it could not drive is still the follower's
    mapper_.forgetStale(25);  // the fresh planner reads the whole grid: no changes to hand on
    resetPlanner();
    if (const auto cell = mapper_.costs().worldToCell({goal_->x, goal_->y})) planner_->setGoal(*cell);
    planned_since_goal_ = false;
    follower_ = planner::PathFollower(config_.follower);
    log("escape: re-planned from scratch");
  }
  return false;
}

void VehicleAgent::step(std::chrono::milliseconds timeout, std::chrono::milliseconds fix_wait) {
  // Wait for the next scan, but never past the laser watchdog's deadline (threaded: the wait is
  // on the scan mailbox, not on the device). Then odometry and the fix up to that moment, so
  // that the scan is placed with the pose it was taken from.
  auto wait = timeout;
  if (config_.threaded_io && held_by_.empty()) {
    // Wake for the watchdogs too: two periods after the last scan, and after the last reading
    // of the board (which comes every 20 ms, not with the scans).
    double due = 1e9;
    if (last_scan_s_ >= 0) due = last_scan_s_ + config_.faults.laser_stale_periods * scanPeriodS();
    if (had_feedback_) due = std::min(due, last_feedback_s_ + config_.faults.motor_stale_periods * scanPeriodS());
    const double left_ms = std::ceil((due - now()) * 1000.0);
    if (left_ms < 1e8) wait = std::clamp(std::chrono::milliseconds(static_cast<long>(left_ms)), std::chrono::milliseconds(0), timeout);
  }
  const auto scan = io_.nextScan(wait);
  last_changes_.clear();
  const double now_s = now();
  if (scan) {
    ++scans_received_;
    last_scan_s_ = now_s;
  }
  readMotor(now_s);
  readFix(now_s, scan.has_value(), fix_wait);
  watchLinks();
  io_.setVehicleSpeed(follower_.speed(), 0.0);
  const bool held = applyFaultPolicy(now_s);
  if (!localization_.status(now_s).initialised) {
    if (state_ == AgentState::Localizing && now_s - goal_set_s_ > 10.0) {
      state_ = AgentState::Failed;
      const LinkReport nav = io_.nav200();
      failure_ = "no position fix from the NAV200 within 10 s (" +
                 (nav.error.empty() ? std::string("too few reflectors in view?") : nav.error) + ")";
    }
    if (!held) command(0.0, 0.0);
    return;
  }
  if (!scan) return;  // the last command stands: within the watchdog's two periods
  const auto scan_received = scan->received;
  const planner::Pose2 pose_now = localization_.poseAt(now_s).value_or(pose());

  // Map: the scan into the grid; only cells whose cost changed go to the planner.
  const auto changes = mapper_.integrate(pose_now, scan->ranges_m, scan->angle_min_rad, scan->angle_increment_rad);
  if (!changes.empty()) {
    planner_->updateCells(forPlanner(changes));
  }
  last_changes_ = changes;
  last_scan_ = *scan;
  last_scan_pose_ = pose_now;

  if (held) return;
  if (!goal_ || state_ == AgentState::Idle || state_ == AgentState::Arrived || state_ == AgentState::Failed) {
    command(0.0, 0.0);
    return;
  }
  const TrafficRoom room = trafficRoom(pose_now);
  const double traffic_room = room.room_m;
  // Standing at the end of its claim (another vehicle holds what comes next) is waiting, not
  // being stuck; standing for want of a stop point on a new path is neither, and counts.
  traffic_held_ = !room.off_path && traffic_room < 0.1 && follower_.speed() < 0.05;
  if (traffic_held_) progress_since_s_ = -1.0;
  if (watchProgress(now_s, pose_now)) return;
  // Backing off: the vehicle stood with its own cell inside an obstacle's zone, or an obstacle
  // right in front held it; it reverses a little along where it came from, then plans again.
  if (backing_) {
    const double moved = std::hypot(pose_now.x - backing_from_.x, pose_now.y - backing_from_.y);
    if (moved >= 0.3 || now_s - backing_since_s_ > 5.0 || !rearIsClear(pose_now)) {
      backing_ = false;
      ++backoffs_;
      command(0.0, 0.0);
      plan(true);
      return;
    }
    command(-0.1, -0.1);
    return;
  }
  const bool stuck = (state_ == AgentState::Blocked && last_status_ == PlanStatus::StartBlocked && blocked_since_s_ >= 0 &&
                      now_s - blocked_since_s_ > 1.0) ||
                     (estop_since_s_ >= 0 && now_s - estop_since_s_ > 2.0);
  if (stuck && backoffs_ < 6 && rearIsClear(pose_now)) {
    backing_ = true;
    backing_from_ = pose_now;
    backing_since_s_ = now_s;
    estop_since_s_ = -1.0;
    follower_.stop();
    command(-0.1, -0.1);
    return;
  }
  // A new goal given under way: planned at once (traffic control sees where it goes), driven
  // once the wheels stand, from where they stand (the path began where the vehicle was told):
  // braked, standing, it takes a new path from here, as after a turn it could not make at speed.
  if (settling_ && (wheel_speed_m_s_ <= 0.02 || now_s - goal_set_s_ >= 2.0)) {
    settling_ = false;
    const auto& path = follower_.path();
    if (!path.empty() && std::hypot(path.front().x - pose_now.x, path.front().y - pose_now.y) > 0.03) follower_.brake();
  }
  // A path crossed by newly seen obstacles is re-planned; the start is always the vehicle's cell.
  // (and when the vehicle has braked to take a new path that it could not join at speed).
  plan(!changes.empty() || traffic_cells_changed_ || state_ == AgentState::Blocked ||
       (follower_.braking() && follower_.speed() < 0.05));
  traffic_cells_changed_ = false;
  if (state_ != AgentState::Moving || settling_) {
    command(0.0, 0.0);
    return;
  }
  const double dt = last_step_s_ < 0 ? 0.04 : std::clamp(now_s - last_step_s_, 0.0, 0.2);
  last_step_s_ = now_s;
  follower_.setStopAhead(traffic_room);
  const planner::DriveCommand c = follower_.update(pose_now, dt, obstacleAhead(*scan, pose_now), turnIsClear(*scan));
  if (c.emergency_stop) {
    ++emergency_stops_;
    if (estop_since_s_ < 0) estop_since_s_ = now_s;
    // Held by something in the way that the map does not block (so no re-plan goes round it)
    // and with no room left to back off: as unreachable as a goal without a path.
    if (now_s - estop_since_s_ > config_.blocked_timeout_s) {
      state_ = AgentState::Failed;
      follower_.stop();
      command(0.0, 0.0);
      failure_ = "goal unreachable: an obstacle in the way held the vehicle for " +
                 std::to_string(static_cast<int>(config_.blocked_timeout_s)) + " s (backed off " +
                 std::to_string(backoffs_) + " times)";
      return;
    }
  } else {
    estop_since_s_ = -1.0;
  }
  command(c.left_m_s, c.right_m_s);
  scan_to_command_us_.add(std::chrono::duration<double, std::micro>(WallClock::now() - scan_received).count());
  tracking_error_m_.add(c.cross_track_m);
  if (c.arrived) {
    state_ = AgentState::Arrived;
    command(0.0, 0.0);
  } else if (c.goal_missed) {
    state_ = AgentState::Failed;
    command(0.0, 0.0);
    failure_ = "could not stop within " + std::to_string(static_cast<int>(config_.follower.goal_tolerance_m * 200)) +
               " cm of the goal (" + std::to_string(std::hypot(pose_now.x - goal_->x, pose_now.y - goal_->y)) + " m off)";
  }
}

planner::LocalizationStatus VehicleAgent::localizationStatus() const { return localization_.status(now()); }

void VehicleAgent::shutdown() { io_.shutdown(); }

std::optional<std::string> VehicleAgent::resetError() {
  if (motor_fault_.empty()) return std::nullopt;
  const auto board = io_.clearMotorAlarm();
  if (!board) {
    const LinkReport l = io_.motor();
    return "the motor board did not take the alarm reset" + (l.error.empty() ? std::string() : ": " + l.error);
  }
  if (!board->faults.empty()) {
    std::string names;
    for (const auto& f : board->faults) names += (names.empty() ? "" : ", ") + f;
    return "the motor board still reports " + names;
  }
  log("motor: fault " + motor_fault_ + " cleared by resetError");
  motor_fault_.clear();
  return std::nullopt;
}

}  // namespace agv::server
