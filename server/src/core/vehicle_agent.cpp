#include "agv/server/vehicle_agent.hpp"

#include <cmath>
#include <limits>

namespace agv::server {

using Clock = std::chrono::steady_clock;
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
      lms_(config_.lms151),
      nav_(config_.nav200),
      motor_(config_.motor),
      localization_(config_.localization),
      mapper_(config_.map, config_.mapper),
      follower_(config_.follower) {
  planner::PlannerOptions po;
  po.cost.cost_weight = config_.cost_weight;
  po.cost.unknown_is_free = true;
  planner_ = planner::makePlanner(config_.algorithm, mapper_.costs(), po);
  started_ = last_step_ = Clock::now();
}

VehicleAgent::~VehicleAgent() { shutdown(); }

void VehicleAgent::setGoal(const planner::Pose2& goal) {
  goal_ = goal;
  failure_.clear();
  state_ = AgentState::Localizing;
  const auto cell = mapper_.costs().worldToCell({goal.x, goal.y});
  if (!cell) {
    state_ = AgentState::Failed;
    failure_ = "goal outside the map";
    return;
  }
  planner_->setGoal(*cell);
  blocked_since_ = {};
  goal_set_ = Clock::now();
}

double VehicleAgent::obstacleAhead(const devices::sick::LaserScan& scan) const {
  // The nearest echo in the corridor the vehicle sweeps when driving straight ahead, measured
  // from the front of the vehicle (the scanner sits at its front).
  double nearest = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < scan.ranges_m.size(); ++i) {
    const double r = scan.ranges_m[i];
    if (!std::isfinite(r)) continue;
    const double a = scan.angle_min_rad + static_cast<double>(i) * scan.angle_increment_rad;
    const double x = r * std::cos(a), y = r * std::sin(a);
    if (x > 0 && std::abs(y) < config_.vehicle_half_width_m + 0.05) nearest = std::min(nearest, x);
  }
  return nearest;
}

void VehicleAgent::plan(bool changed) {
  const auto here = mapper_.costs().worldToCellClamped({pose().x, pose().y});
  planner_->setStart(here);
  const bool first = !follower_.hasPath();
  if (!changed && !first && state_ == AgentState::Moving) return;
  const auto t0 = Clock::now();
  const planner::PlanResult r = planner_->plan();
  const double us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  if (first) {
    ++plans_from_scratch_;
  } else {
    ++replans_;
    replan_us_.push_back(us);
  }
  if (r.found()) {
    blocked_since_ = {};
    forgot_ = false;
    // The grid path runs between cell centres; it ends at the goal itself.
    std::vector<planner::Point2> corners = r.world_path;
    corners.back() = {goal_->x, goal_->y};
    auto path = planner::smoothPath(corners, 0.4, 0.05);
    if (!path.empty()) path.front() = {pose().x, pose().y};
    if (first) {
      follower_.setPath(std::move(path), goal_->theta);
    } else {
      follower_.replacePath(std::move(path));
    }
    state_ = AgentState::Moving;
    return;
  }
  // No path now: stop and wait (a moving obstacle may clear), give up after the timeout.
  const auto now = Clock::now();
  if (blocked_since_ == Clock::time_point{}) blocked_since_ = now;
  // Obstacles seen earlier but out of view now (a person who crossed) may be gone: after a while
  // forget those not seen for a second and try again.
  if (now - blocked_since_ > std::chrono::seconds(2) && !forgot_) {
    forgot_ = true;
    const auto changes = mapper_.forgetStale(25);
    if (!changes.empty()) {
      planner_->updateCells(changes);
      const planner::PlanResult retry = planner_->plan();
      ++replans_;
      if (retry.found()) {
        blocked_since_ = {};
        forgot_ = false;
        std::vector<planner::Point2> corners = retry.world_path;
        corners.back() = {goal_->x, goal_->y};
        follower_.replacePath(planner::smoothPath(corners, 0.4, 0.05));
        state_ = AgentState::Moving;
        return;
      }
    }
  }
  state_ = AgentState::Blocked;
  follower_.stop();
  if (std::chrono::duration<double>(now - blocked_since_).count() > config_.blocked_timeout_s) {
    state_ = AgentState::Failed;
    failure_ = "goal unreachable: " + std::string(planner::toString(r.status)) + " for " +
               std::to_string(static_cast<int>(config_.blocked_timeout_s)) + " s";
  }
}

void VehicleAgent::step(std::chrono::milliseconds timeout) {
  // Wait for the next scan first, then bring odometry and the fix up to that moment, so that the
  // scan is placed with the pose it was taken from (a turn of 1 rad/s makes 0.04 rad per period).
  const auto scan = lms_.poll(timeout);
  const double now_s = std::chrono::duration<double>(Clock::now() - started_).count();
  if (const auto m = motor_.poll()) {
    if (have_odometry_) localization_.predict(m->left_distance_m - last_left_, m->right_distance_m - last_right_, now_s);
    last_left_ = m->left_distance_m;
    last_right_ = m->right_distance_m;
    have_odometry_ = true;
  }
  if (const auto fix = nav_.poll(std::chrono::milliseconds(0)); fix && fix->valid) {
    localization_.correct({fix->x_m, fix->y_m, fix->heading_rad}, now_s);
  }
  if (!localization_.status(now_s).initialised) {
    if (state_ == AgentState::Localizing && Clock::now() - goal_set_ > std::chrono::seconds(10)) {
      state_ = AgentState::Failed;
      failure_ = "no position fix from the NAV200 within 10 s (" +
                 (nav_.lastError().empty() ? std::string("too few reflectors in view?") : nav_.lastError()) + ")";
    }
    return;
  }
  if (!scan) return;
  const auto scan_received = scan->received;
  const double scan_s = std::chrono::duration<double>(scan_received - started_).count();
  const planner::Pose2 pose_now = localization_.poseAt(scan_s).value_or(pose());

  // Map: the scan into the grid; only cells whose cost changed go to the planner.
  const auto changes = mapper_.integrate(pose_now, scan->ranges_m, scan->angle_min_rad, scan->angle_increment_rad);
  if (!changes.empty()) planner_->updateCells(changes);

  if (!goal_ || state_ == AgentState::Idle || state_ == AgentState::Arrived || state_ == AgentState::Failed) {
    motor_.setWheelSpeeds(0.0, 0.0);
    return;
  }
  // A path blocked by a newly seen obstacle is re-planned; the start is always the vehicle's cell.
  bool on_path_blocked = false;
  if (!changes.empty() && follower_.hasPath()) on_path_blocked = true;
  plan(on_path_blocked || state_ == AgentState::Blocked);
  if (state_ != AgentState::Moving) {
    motor_.setWheelSpeeds(0.0, 0.0);
    return;
  }
  const auto now = Clock::now();
  const double dt = std::min(0.2, std::chrono::duration<double>(now - last_step_).count());
  last_step_ = now;
  const planner::DriveCommand c = follower_.update(pose_now, dt, obstacleAhead(*scan));
  if (c.emergency_stop) ++emergency_stops_;
  motor_.setWheelSpeeds(c.left_m_s, c.right_m_s);
  scan_to_command_us_.push_back(std::chrono::duration<double, std::micro>(Clock::now() - scan_received).count());
  tracking_error_m_.push_back(c.cross_track_m);
  if (c.arrived) {
    state_ = AgentState::Arrived;
    motor_.setWheelSpeeds(0.0, 0.0);
  }
}

planner::LocalizationStatus VehicleAgent::localizationStatus() const {
  return localization_.status(std::chrono::duration<double>(Clock::now() - started_).count());
}

void VehicleAgent::shutdown() {
  motor_.shutdown();
  lms_.shutdown();
  nav_.shutdown();
}

}  // namespace agv::server
