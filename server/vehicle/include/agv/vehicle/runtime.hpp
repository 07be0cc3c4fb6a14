#pragma once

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

  void start();
  void stop();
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
  bool paused() const override;

  GoalResult goalResult() const override;
  VehicleSnapshot snapshot() const override;
  const std::string& id() const override { return id_; }
  bool online() const override;
  /// Cost cells changed since the last call (the loop's view of what its scanner found).
  std::vector<planner::CellChange> takeChanges() override;
  void setListener(std::function<void()> listener) override;

 private:
  void run(const std::stop_token& stop);
  /// Tells the fleet (see FleetVehicle::setListener); called under mutex_.
  void notifyLocked();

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
  std::condition_variable_any reset_answered_;  ///< waits end when the loop stops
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
