#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "agv/devices/io/worker.hpp"
#include "agv/planner/occupancy_grid.hpp"
#include "agv/vehicle/agent.hpp"
#include "agv/vehicle/fleet_vehicle.hpp"

namespace agv::server {

/// A vehicle's navigation loop in its own thread. Thread-safe: the fleet and the API talk to it
/// through goTo/halt/pause and read snapshot(); only the thread touches the agent.
class VehicleRuntime final : public FleetVehicle {
 public:
  VehicleRuntime(std::string id, AgentConfig config);
  ~VehicleRuntime();
  VehicleRuntime(const VehicleRuntime&) = delete;
  VehicleRuntime& operator=(const VehicleRuntime&) = delete;

  /// Starts the loop in its own thread (worker "vehicle <id>").
  void start();
  void stop();
  /// A lockstep simulation: the loop gets no thread; the caller turns it with cycle(), on the
  /// agent's own clock (AgentConfig::clock).
  void startStepped();
  /// One turn of the loop: the commands taken, one agent step (waiting up to `scan_wait` for a
  /// scan, `fix_wait` for a due fix), the snapshot and the goal's result updated. The worker
  /// calls it in a loop; a stepped caller calls it from its own thread.
  void cycle(std::chrono::milliseconds scan_wait, std::chrono::milliseconds fix_wait);
  /// Stepped only (the caller's thread owns it then): the loop's agent.
  VehicleAgent& agent() { return *agent_; }
  /// In a simulation: where the loop reads the world's contact counts for its snapshot.
  void setSimProbe(std::function<SimContacts()> probe) { sim_probe_ = std::move(probe); }

  /// Drives to `goal`; returns the goal's number, which goalResult() reports on.
  std::uint64_t goTo(const planner::Pose2& goal) override;
  /// Stops and forgets the goal.
  void halt() override;
  void setPaused(bool paused) override;
  /// Through the loop: clears a latched motor fault once the board reports healthy. nullopt when
  /// accepted (or there was nothing to clear), else why it was refused.
  std::optional<std::string> resetError() override;
  std::optional<std::string> setMap(const planner::OccupancyGrid& known) override;
  bool paused() const override;

  GoalResult goalResult() const override;
  VehicleSnapshot snapshot() const override;
  const std::string& id() const override { return id_; }
  bool online() const override;
  /// Cost cells changed since the last call (the loop's view of what its scanner found).
  std::vector<planner::CellChange> takeChanges() override;
  void setListener(std::function<void()> listener) override;
  void setTraffic(std::optional<planner::Point2> stop_at, std::vector<planner::IgnoredBox> others,
                  std::vector<planner::Cell> obstacles) override;

 private:
  void run(const std::stop_token& stop);
  /// Tells the fleet (see FleetVehicle::setListener); called under mutex_.
  void notifyLocked();
  /// The loop's clock in seconds (the agent's, else the steady clock).
  double loopSeconds() const;
  /// What the loop keeps between its turns (only the loop touches it).
  struct Loop {
    std::optional<planner::Pose2> goal;  ///< the goal being driven (kept while paused)
    std::uint64_t seq = 0;
    bool paused = false;
    double links_up_since = -1.0;  ///< when the links were last all up: offline after a while
    bool links_ever_up = false;
    std::uint64_t cycles = 0;
  };
  Loop loop_state_;
  bool stepped_ = false;
  std::optional<planner::Point2> traffic_stop_;  ///< under mutex_, taken by the loop
  std::vector<planner::IgnoredBox> fleet_bodies_;
  std::vector<planner::Cell> traffic_obstacles_;
  bool traffic_changed_ = false;

  std::string id_;
  AgentConfig config_;
  std::function<SimContacts()> sim_probe_;
  std::function<void()> listener_;  ///< under mutex_
  std::unique_ptr<VehicleAgent> agent_;
  mutable std::mutex mutex_;
  // Commands (under mutex_), taken by the thread:
  std::optional<planner::Pose2> pending_goal_;
  bool pending_halt_ = false;
  bool paused_ = false;
  bool pause_changed_ = false;
  int reset_requests_ = 0, reset_done_ = 0;
  std::optional<std::string> reset_refused_;
  std::condition_variable_any reset_answered_;  ///< waits end when the loop stops (also setMap's)
  std::optional<planner::OccupancyGrid> pending_map_;  ///< setMap's, for the loop to take
  int map_requests_ = 0, map_done_ = 0;
  /// A link not up for this long makes the vehicle offline (the fleet then pauses its mission);
  /// shorter outages are the loop's to ride out.
  double offline_after_s_ = 5.0;
  std::uint64_t goal_seq_ = 0;
  GoalResult result_;
  VehicleSnapshot snapshot_;
  std::vector<planner::CellChange> changes_;
  /// The loop (worker "vehicle <id>"); last, so it stops before the state it uses goes.
  devices::io::Worker loop_;
};

}  // namespace agv::server
