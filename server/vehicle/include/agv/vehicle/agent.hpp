#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "agv/devices/motor/motor_driver.hpp"
#include "agv/devices/nav200/nav200_driver.hpp"
#include "agv/devices/sick/lms151_driver.hpp"
#include "agv/vehicle/vehicle_io.hpp"
#include "agv/planner/localization.hpp"
#include "agv/planner/clearance.hpp"
#include "agv/planner/path_follower.hpp"
#include "agv/planner/planner.hpp"
#include "agv/planner/running_stats.hpp"
#include "agv/planner/scan_mapper.hpp"

namespace agv::server {

/// The loop's fault policy (docs/devices.md has it as a table): what it does when a device goes
/// quiet or reports a fault, and when the vehicle makes no progress.
struct FaultPolicy {
  /// No scan for this many scan periods: the wheels get zero at once (braking at the board's
  /// deceleration), and the vehicle stands until scans are back.
  double laser_stale_periods = 2.0;
  /// No motor feedback for this many scan periods: the vehicle is uncontrolled (error).
  double motor_stale_periods = 2.0;
  /// A gap in the NAV200 fixes is bridged by odometry for this far and this long moving (standing
  /// adds no drift), at no more
  /// than `dead_reckoning_speed_m_s` once it has lasted `dead_reckoning_slow_after_s`; beyond it
  /// the vehicle stops until a fix comes.
  double dead_reckoning_max_m = 3.0;
  double dead_reckoning_max_s = 5.0;
  double dead_reckoning_slow_after_s = 0.6;  ///< five missed fixes at 8 Hz: a blip never slows
  double dead_reckoning_speed_m_s = 0.5;
  /// Stopped for want of a fix this long while the NAV200 answers (too few reflectors in view,
  /// not a link fault, which the fleet rides out as offline): the goal fails.
  double position_lost_fail_s = 10.0;
  /// Progress: the vehicle's position leaving a circle of this radius. None for
  /// `progress_alarm_s` (device holds not counted): the `noProgress` alarm and an escape, one
  /// stage every `escape_stage_s` (wait standing, back off, re-plan from scratch with the way
  /// ahead taken as impassable where a way round is left); none for `progress_fail_s`: the goal
  /// fails.
  double progress_radius_m = 0.5;
  double progress_alarm_s = 10.0;
  double escape_stage_s = 3.0;
  double progress_fail_s = 30.0;
};

/// Something that holds or slows the vehicle now, as the operator sees it.
struct Alarm {
  std::string code;     ///< laserLost, positionLost, deadReckoning, motorSilent, motorFault, noProgress
  std::string device;   ///< lms151, nav200, motor, or "" for the loop itself
  std::string message;  ///< what and why, with figures
  double since_s = 0.0; ///< on the loop's clock
};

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
  double vehicle_half_length_m = 0.4;
  double blocked_timeout_s = 10.0;  ///< no path this long: give up with a reason
  int max_blocked_episodes = 4;     ///< blocked more often than this on the way: give up too
  /// Within `turn_back_hold_s` of braking for a new path, another new path that a moving vehicle
  /// cannot join without stopping is taken only once the blockage on the path it drives is
  /// nearer than `turn_back_horizon_m`.
  double turn_back_horizon_m = 2.5;
  double turn_back_hold_s = 8.0;
  /// The loop's clock in seconds. Empty: the wall clock. A lockstep simulation passes its own.
  std::function<double()> clock;
  FaultPolicy faults;
  /// true: each driver in a thread of its own (VehicleIo); false: polled from the loop's thread
  /// (a lockstep simulation, with the waits it passes to step()).
  bool threaded_io = true;
  /// Link changes and fault reactions, one line each ("nav200: link up -> down: ..."); may be empty.
  std::function<void(const std::string&)> log;
  /// 0: take a NAV200 fix whenever the unit's rate allows, without waiting. N > 0: request one
  /// every N-th scan and wait for its answer (a lockstep simulation does, for determinism).
  int fix_every_n_scans = 0;
  /// A re-plan keeps the path being driven while every cell ahead on it costs less than this
  /// (0 = always take the new path). Inflated costs: 253 inscribed, 252..1 decaying outwards.
  std::uint8_t keep_path_below_cost = 128;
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
  /// Drops the goal: the vehicle stops where it is and waits (idle).
  void clearGoal();
  const std::optional<planner::Pose2>& goal() const { return goal_; }
  /// Traffic control's limit: along its path the vehicle drives no further than `stop_at` (its
  /// reference point), braking to a standstill there without an emergency stop; nullopt lifts it.
  /// Standing at the limit is not a lack of progress.
  void setTrafficStop(std::optional<planner::Point2> stop_at) { traffic_stop_ = stop_at; }
  const std::optional<planner::Point2>& trafficStop() const { return traffic_stop_; }
  /// Standing at traffic control's limit now.
  bool heldByTraffic() const { return traffic_held_; }
  /// The other vehicles of the fleet (their footprints with a margin): their echoes are not
  /// obstacles of the map, so no plan goes round a vehicle that traffic control keeps apart
  /// anyway; the bumper check ahead still stops for them.
  void setFleetBodies(std::vector<planner::IgnoredBox> others) { mapper_.setIgnoredBoxes(std::move(others)); }
  /// Cells the planner takes as obstacles besides its map (traffic control's: the others' places
  /// while this vehicle gets out of their way); D* Lite updates only the cells that change.
  void setTrafficObstacles(std::vector<planner::Cell> cells);
  /// The speed commanded last (m/s).
  double commandedSpeed() const { return follower_.speed(); }
  /// One cycle: scan, odometry, fix, the fault policy, map, plan, follow, command. Waits up to
  /// `timeout` for a scan, and never past the laser watchdog's deadline. `fix_wait`: how long a
  /// synchronous loop waits for the NAV200's answer when a fix is due (lockstep).
  void step(std::chrono::milliseconds timeout = std::chrono::milliseconds(100),
            std::chrono::milliseconds fix_wait = std::chrono::milliseconds(0));
  /// What holds or slows the vehicle now (empty when nothing does).
  const std::vector<Alarm>& alarms() const { return alarms_; }
  /// The motor board is faulted or silent: the vehicle is not under control. Empty when not.
  const std::string& motorError() const { return motor_error_; }
  /// The longest distance bridged by odometry between two fixes since restart().
  double longestDeadReckoningM() const { return longest_dead_reckoning_m_; }
  /// Clears a latched motor fault: an alarm reset on the board, accepted only when the board
  /// then reports healthy. nullopt when accepted (or nothing to clear), else why not.
  std::optional<std::string> resetError();
  /// A new known map: the mapper and the planner start again from it, the goal goes; where it
  /// stands and its localization stay.
  void setMap(planner::OccupancyGrid known);
  /// When the last wheel command other than a stop went out (loop clock); < 0 if none yet.
  double lastDriveCommandS() const { return last_drive_command_s_; }
  /// Stops the wheels and closes the links.
  void shutdown();
  /// Forgets what the loop learnt (pose, sensed obstacles, plan, statistics) but keeps the links:
  /// a lockstep simulation calls it once the devices are up, so that its run starts clean.
  void restart();
  /// Every device link is up and a scan has arrived.
  bool linksUp() const;
  std::uint64_t scansReceived() const { return scans_received_; }
  /// Cells of the cost grid the last step changed (what goes to the planner; for the UI too).
  const std::vector<planner::CellChange>& lastChanges() const { return last_changes_; }
  /// The last scan and the pose it was placed with.
  const std::optional<devices::sick::LaserScan>& lastScan() const { return last_scan_; }
  const planner::Pose2& lastScanPose() const { return last_scan_pose_; }
  devices::LinkState lms151Link() const { return io_.lms151().state; }
  devices::LinkState nav200Link() const { return io_.nav200().state; }
  devices::LinkState motorLink() const { return io_.motor().state; }

  AgentState state() const { return state_; }
  /// A new goal was given under way and the wheels still roll out: its path is planned, but
  /// driven only from where they stand (not yet the path being driven).
  bool settling() const { return settling_; }
  const std::string& failureReason() const { return failure_; }
  const planner::Pose2& pose() const { return localization_.pose(); }
  planner::LocalizationStatus localizationStatus() const;
  const std::vector<planner::Point2>& plannedPath() const { return follower_.path(); }
  std::uint64_t replans() const { return replans_; }
  std::uint64_t plansFromScratch() const { return plans_from_scratch_; }
  /// The wall time of each re-plan (us) and from a scan's arrival to its wheel command (us) since
  /// restart(): the last RunningStats::kDefaultWindow samples (p50, p99, max over them; back()
  /// the latest) and lifetime count and max, in bounded memory however long the process runs.
  const planner::RunningStats& replanUs() const { return replan_us_; }
  const planner::RunningStats& scanToCommandUs() const { return scan_to_command_us_; }
  /// Distance from the path being driven at each control step since the goal was set (the last
  /// window of them), and the largest and RMS of all of them.
  const planner::RunningStats& trackingErrorM() const { return tracking_error_m_; }
  double trackingMaxM() const { return tracking_error_m_.lifetimeMax(); }
  double trackingRmsM() const { return tracking_error_m_.lifetimeRms(); }
  const planner::ScanMapper& mapper() const { return mapper_; }
  std::uint64_t emergencyStops() const { return emergency_stops_; }

 private:
  void plan(bool changed);
  double obstacleAhead(const devices::sick::LaserScan& scan, const planner::Pose2& pose) const;
  double now() const;
  bool turnIsClear(const devices::sick::LaserScan& scan) const;
  bool rearIsClear(const planner::Pose2& pose) const;
  planner::Footprint footprint() const { return {config_.vehicle_half_length_m, config_.vehicle_half_width_m}; }
  void replacePlan(const planner::PlanResult& r, bool first);
  void readMotor(double t);
  void readFix(double t, bool scan_arrived, std::chrono::milliseconds fix_wait);
  void watchLinks();
  /// The fault policy: which device holds the vehicle now; alarms rebuilt. True when held.
  bool applyFaultPolicy(double t);
  /// The progress watchdog; true when it has taken the step (escape or failure).
  bool watchProgress(double t, const planner::Pose2& pose);
  void command(double left_m_s, double right_m_s);
  /// The mapper, planner and follower from config_.map, no goal (restart, setMap).
  void startFromMap();
  /// A planner from scratch on the mapper's costs (at restart, and as the last escape).
  void resetPlanner();
  void log(const std::string& line) const;
  double scanPeriodS() const { return 1.0 / std::max(1.0, config_.lms151.frequency_hz); }

  AgentConfig config_;
  VehicleIo io_;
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
  double last_step_s_ = -1.0;
  double blocked_since_s_ = -1.0;  ///< < 0: not blocked
  double goal_set_s_ = 0.0;
  bool forgot_ = false;
  bool planned_since_goal_ = false;
  bool settling_ = false;  ///< a new goal given under way: planned, not driven until the wheels stand
  double wheel_speed_m_s_ = 0.0;  ///< the faster wheel's speed, as the board last reported it
  int blocked_episodes_ = 0;
  planner::PlanStatus last_status_ = planner::PlanStatus::Found;
  bool backing_ = false;
  planner::Pose2 backing_from_{};
  double backing_since_s_ = 0.0;
  double estop_since_s_ = -1.0;
  int backoffs_ = 0;
  double last_turn_back_s_ = -1.0;
  double last_odometry_s_ = 0.0;  ///< when the wheels were last read  ///< when the vehicle last braked to take a new path
  std::uint64_t replans_ = 0, plans_from_scratch_ = 0, emergency_stops_ = 0, scans_received_ = 0;
  planner::RunningStats replan_us_, scan_to_command_us_, tracking_error_m_;
  std::vector<planner::CellChange> last_changes_;
  std::optional<devices::sick::LaserScan> last_scan_;
  planner::Pose2 last_scan_pose_{};

  // The fault policy's state.
  double last_scan_s_ = -1.0, last_feedback_s_ = -1.0, last_fix_s_ = -1.0;
  bool had_feedback_ = false;
  std::uint64_t motor_connection_ = 0;
  double dead_reckoned_m_ = 0.0;  ///< odometry travelled since the last accepted fix
  double dead_reckoned_s_ = 0.0;  ///< time spent moving since the last accepted fix
  double longest_dead_reckoning_m_ = 0.0;
  std::string motor_fault_;       ///< latched fault names from the board
  std::string motor_error_;
  std::vector<Alarm> alarms_;
  std::string held_by_;           ///< the alarm code holding the vehicle last step ("" none)
  devices::LinkState last_links_[3] = {devices::LinkState::Down, devices::LinkState::Down, devices::LinkState::Down};
  double last_drive_command_s_ = -1.0;
  // The progress watchdog.
  planner::Pose2 progress_anchor_{};
  double progress_since_s_ = -1.0;
  std::optional<planner::Point2> traffic_stop_;
  bool traffic_held_ = false;
  std::vector<planner::Cell> traffic_cells_;  ///< sorted (y, x)
  bool traffic_cells_changed_ = false;
  bool trafficCell(const planner::Cell& c) const;
  std::vector<planner::CellChange> forPlanner(std::vector<planner::CellChange> changes) const;
  /// How far the vehicle may drive along its path before traffic control's limit (infinity
  /// without one), and whether the limit lay off the path being driven.
  struct TrafficRoom {
    double room_m = std::numeric_limits<double>::infinity();
    bool off_path = false;
  };
  struct LastRoom {
    double room_m = 0.0, driven_m = 0.0;
    planner::Point2 at;
  };
  std::optional<LastRoom> traffic_room_last_;
  TrafficRoom trafficRoom(const planner::Pose2& pose);
  int escapes_ = 0;
  double escape_wait_until_s_ = -1.0;
  /// The escape's re-plan: cells of the way ahead where the vehicle could not get through
  /// (a passage its planner allows but its body does not turn into), obstacles for its planner
  /// until the goal changes. Sorted as traffic_cells_.
  std::vector<planner::Cell> impasse_cells_;
  void markImpasse(const planner::Pose2& pose);
  std::uint64_t replans_at_anchor_ = 0;
};

}  // namespace agv::server
