#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "agv/devices/motor/motor_driver.hpp"
#include "agv/devices/nav200/nav200_driver.hpp"
#include "agv/devices/sick/lms151_driver.hpp"
#include "agv/planner/localization.hpp"
#include "agv/planner/path_follower.hpp"
#include "agv/planner/planner.hpp"
#include "agv/planner/scan_mapper.hpp"

namespace agv::server {

struct AgentConfig {
  devices::sick::Lms151Config lms151;
  devices::nav200::Nav200Config nav200;
  devices::motor::MotorConfig motor;
  planner::OccupancyGrid map;  ///< the known map (static obstacles), e.g. 0.30 m cells
  planner::Algorithm algorithm = planner::Algorithm::DStarLite;
  double cost_weight = 2.0;
  planner::ScanMapperOptions mapper;
  planner::FollowerOptions follower;
  planner::LocalizationOptions localization;
  double vehicle_half_width_m = 0.3;
  double blocked_timeout_s = 10.0;  ///< no path this long: give up with a reason
};

enum class AgentState { Idle, Localizing, Moving, Blocked, Arrived, Failed };
std::string_view toString(AgentState s);

/// The paper's loop for one vehicle, through its device drivers only: NAV200 fixes fused with
/// motor odometry (EKF); each LMS151 scan traced into the map (changed cells only) and handed to
/// D* Lite (or D*), which re-plans from the vehicle's cell, never from scratch; the path smoothed
/// and followed (pure pursuit, speed profile, emergency stop); wheel speeds to the motor board.
/// Runs in the caller's thread: call step() in a loop (each step waits for the next scan).
class VehicleAgent {
 public:
  explicit VehicleAgent(AgentConfig config);
  ~VehicleAgent();

  void setGoal(const planner::Pose2& goal);
  /// One cycle: odometry, fix, scan, map, plan, follow, command. Waits up to `timeout` for a scan.
  void step(std::chrono::milliseconds timeout = std::chrono::milliseconds(100));
  /// Stops the wheels and closes the links.
  void shutdown();

  AgentState state() const { return state_; }
  const std::string& failureReason() const { return failure_; }
  const planner::Pose2& pose() const { return localization_.pose(); }
  planner::LocalizationStatus localizationStatus() const;
  const std::vector<planner::Point2>& plannedPath() const { return follower_.path(); }
  std::uint64_t replans() const { return replans_; }
  std::uint64_t plansFromScratch() const { return plans_from_scratch_; }
  const std::vector<double>& replanUs() const { return replan_us_; }
  const std::vector<double>& scanToCommandUs() const { return scan_to_command_us_; }
  const std::vector<double>& trackingErrorM() const { return tracking_error_m_; }
  const planner::ScanMapper& mapper() const { return mapper_; }
  std::uint64_t emergencyStops() const { return emergency_stops_; }

 private:
  void plan(bool changed);
  double obstacleAhead(const devices::sick::LaserScan& scan) const;

  AgentConfig config_;
  devices::sick::Lms151Driver lms_;
  devices::nav200::Nav200Driver nav_;
  devices::motor::MotorDriver motor_;
  planner::Localization localization_;
  planner::ScanMapper mapper_;
  std::unique_ptr<planner::Planner> planner_;
  planner::PathFollower follower_;
  std::optional<planner::Pose2> goal_;
  AgentState state_ = AgentState::Idle;
  std::string failure_;
  bool have_odometry_ = false;
  double last_left_ = 0.0, last_right_ = 0.0;
  std::chrono::steady_clock::time_point started_;
  std::chrono::steady_clock::time_point last_step_;
  std::chrono::steady_clock::time_point blocked_since_{};
  std::chrono::steady_clock::time_point goal_set_{};
  bool forgot_ = false;
  std::uint64_t replans_ = 0, plans_from_scratch_ = 0, emergency_stops_ = 0;
  std::vector<double> replan_us_, scan_to_command_us_, tracking_error_m_;
};

}  // namespace agv::server
