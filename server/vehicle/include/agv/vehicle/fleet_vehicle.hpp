#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"
#include "agv/planner/scan_mapper.hpp"
#include "agv/vehicle/agent.hpp"

namespace agv::server {

/// In a simulation: the vehicle as the world has it (its truth): the contacts of its footprint
/// with the world, counted at every world step, and its true pose.
struct SimContacts {
  std::uint64_t static_objects = 0, people = 0, vehicles = 0, while_driving = 0;
  planner::Pose2 true_pose;
};

/// What the API shows of a vehicle, copied out of its loop after every cycle.
struct VehicleSnapshot {  // NOLINT: a plain record
  std::string id;
  std::string state = "offline";  ///< idle, moving, paused, blocked, error, offline
  planner::Pose2 pose;
  double speed_m_s = 0.0;
  std::optional<std::int64_t> mission_id;
  std::string lms151 = "down", nav200 = "down", motor = "down";
  bool localized = false;
  bool dead_reckoning = false;
  double position_sigma_m = 0.0;
  std::string error;  ///< why the vehicle is in `error` (the motor board faulted or silent)
  std::vector<Alarm> alarms;  ///< what holds or slows it now (the loop's fault policy)
  std::vector<planner::Point2> path;
  bool held_by_traffic = false;  ///< standing at traffic control's limit
  std::vector<planner::Point2> scan;  ///< the last scan's echoes in the map frame (every 4th beam)
  std::uint64_t replans = 0;
  double last_replan_us = 0.0;
  /// From a scan's arrival to the wheel command it led to (while driving), over the loop's last
  /// 4096 such scans (refreshed about once a second); `samples` 0: none yet.
  double scan_to_command_p50_us = 0.0, scan_to_command_p99_us = 0.0;
  std::uint64_t scan_to_command_samples = 0;
  /// Distance from the path being driven: now, and the largest and RMS since the goal was set.
  double tracking_error_m = 0.0, tracking_max_m = 0.0, tracking_rms_m = 0.0;
  double length_m = 0.8, width_m = 0.6;  ///< the footprint
  std::optional<SimContacts> sim;  ///< in a simulation only
};

/// How a goal sent with goTo() ended: `goal` is its number; neither flag while it is driven.
struct GoalResult {
  std::uint64_t goal = 0;
  bool arrived = false;
  bool failed = false;
  std::string reason;
};

/// What the fleet drives a vehicle through: the local navigation loop (VehicleRuntime), a fake in
/// the fleet's tests, a VDA 5050 vehicle behind a broker. Thread-safe.
class FleetVehicle {
 public:
  virtual ~FleetVehicle() = default;
  virtual const std::string& id() const = 0;
  /// Drives to `goal`; returns the goal's number, which goalResult() reports on.
  virtual std::uint64_t goTo(const planner::Pose2& goal) = 0;
  /// Stops and forgets the goal.
  virtual void halt() = 0;
  virtual void setPaused(bool paused) = 0;
  virtual bool paused() const = 0;
  /// Clears a latched fault once the vehicle reports healthy: nullopt when accepted (or nothing
  /// to clear), else why not.
  virtual std::optional<std::string> resetError() = 0;
  virtual GoalResult goalResult() const = 0;
  virtual VehicleSnapshot snapshot() const = 0;
  virtual bool online() const = 0;
  /// Cost cells changed since the last call (what its scanner found).
  virtual std::vector<planner::CellChange> takeChanges() = 0;
  /// Called (from the vehicle's own thread) when a goal ends and when its state changes, so that
  /// the fleet need not poll. The listener must return at once (it wakes the fleet, no more).
  virtual void setListener(std::function<void()> listener) = 0;
  /// Traffic control's word, every round: along its path the vehicle drives no further than
  /// `stop_at` (nullopt: no limit); the others' footprints, whose echoes are not obstacles of its
  /// map; and cells its planner is to take as obstacles (the others' places while it yields).
  virtual void setTraffic(std::optional<planner::Point2> stop_at, std::vector<planner::IgnoredBox> others,
                          std::vector<planner::Cell> obstacles) = 0;
  /// A new known map (an activated map, metres in the same frame): its planner and mapper start
  /// again from it, its goal is dropped. nullopt when taken, else why not.
  virtual std::optional<std::string> setMap(const planner::OccupancyGrid& /*known*/) {
    return std::string("it keeps a map of its own (none is sent to it)");
  }
};

}  // namespace agv::server
