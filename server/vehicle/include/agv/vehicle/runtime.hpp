#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"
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
  std::vector<planner::Point2> scan;  ///< the last scan's echoes in the map frame (every 4th beam)
  std::uint64_t replans = 0;
  double last_replan_us = 0.0;
  /// Distance from the path being driven: now, and the largest and RMS since the goal was set.
  double tracking_error_m = 0.0, tracking_max_m = 0.0, tracking_rms_m = 0.0;
  double length_m = 0.8, width_m = 0.6;  ///< the footprint
  std::optional<SimContacts> sim;  ///< in a simulation only
};

/// A vehicle's navigation loop in its own thread. Thread-safe: the fleet and the API talk to it
/// through goTo/halt/pause and read snapshot(); only the thread touches the agent.
class VehicleRuntime {
 public:
  VehicleRuntime(std::string id, AgentConfig config);
  ~VehicleRuntime();
  VehicleRuntime(const VehicleRuntime&) = delete;
  VehicleRuntime& operator=(const VehicleRuntime&) = delete;

  void start();
  void stop();
  /// In a simulation: where the loop reads the world's contact counts for its snapshot.
  void setSimProbe(std::function<SimContacts()> probe) { sim_probe_ = std::move(probe); }

  /// Drives to `goal`; returns the goal's number, which goalResult() reports on.
  std::uint64_t goTo(const planner::Pose2& goal);
  /// Stops and forgets the goal.
  void halt();
  void setPaused(bool paused);
  /// Through the loop: clears a latched motor fault once the board reports healthy. nullopt when
  /// accepted (or there was nothing to clear), else why it was refused.
  std::optional<std::string> resetError();
  bool paused() const;

  struct GoalResult {
    std::uint64_t goal = 0;
    bool arrived = false;
    bool failed = false;
    std::string reason;
  };
  GoalResult goalResult() const;
  VehicleSnapshot snapshot() const;
  const std::string& id() const { return id_; }
  bool online() const;
  /// Cost of the path from the vehicle's pose to `goal` on its known map (metres); nullopt if
  /// there is none. Runs A* on a copy of the map: callable from any thread.
  std::optional<double> pathCostTo(const planner::Pose2& from, const planner::Pose2& goal) const;
  /// Whether `p` is inside the map and not inside (or touching) a known obstacle.
  bool freeOnMap(const planner::Pose2& p, std::string& why) const;
  const planner::OccupancyGrid& knownCosts() const { return known_costs_; }
  /// Cost cells changed since the last call (the loop's view of what its scanner found).
  std::vector<planner::CellChange> takeChanges();

 private:
  void run();

  std::string id_;
  AgentConfig config_;
  std::function<SimContacts()> sim_probe_;
  planner::OccupancyGrid known_costs_;  ///< the known map inflated as the loop inflates it
  std::unique_ptr<VehicleAgent> agent_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  mutable std::mutex mutex_;
  // Commands (under mutex_), taken by the thread:
  std::optional<planner::Pose2> pending_goal_;
  bool pending_halt_ = false;
  bool paused_ = false;
  bool pause_changed_ = false;
  int reset_requests_ = 0, reset_done_ = 0;
  std::optional<std::string> reset_refused_;
  std::condition_variable reset_answered_;
  /// A link not up for this long makes the vehicle offline (the fleet then pauses its mission);
  /// shorter outages are the loop's to ride out.
  double offline_after_s_ = 5.0;
  std::uint64_t goal_seq_ = 0;
  GoalResult result_;
  VehicleSnapshot snapshot_;
  std::vector<planner::CellChange> changes_;
};

}  // namespace agv::server
