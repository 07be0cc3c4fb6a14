#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "agv/db/mission_store.hpp"
#include "agv/planner/occupancy_grid.hpp"
#include "agv/vehicle/runtime.hpp"

namespace agv::server {

/// One step of a mission: a goal pose (metres, radians) and the station it came from, if any.
struct MissionStep {
  double x = 0.0, y = 0.0, theta = 0.0;
  std::optional<std::string> station;
};

/// Missions from the database driven by the vehicles: a queue by priority, then deadline, then
/// age; assignment to the idle vehicle with the cheapest planned path to the first step (or the
/// vehicle named); each step through the vehicle's loop; completion, failure with the reason,
/// pause while the vehicle is offline or paused; on start, interrupted missions are resumed.
class FleetManager {
 public:
  using Clock = std::function<std::int64_t()>;  ///< Unix time in ms
  using EventSink = std::function<void(const db::MissionEvent&, const db::Mission&)>;

  FleetManager(db::MissionStore& store, std::mutex& db_mutex, std::vector<VehicleRuntime*> vehicles, Clock now);
  ~FleetManager();

  /// Resumes what the database holds unfinished, then ticks in a thread every 100 ms.
  void start();
  void stop();
  /// One round: results of the active missions, then assignments. Public for tests.
  void tick();

  /// Cancels a mission; false if it is final already.
  bool cancel(std::int64_t id, const std::string& reason);
  /// Operator actions on a vehicle: pause, resume, stop, resetError. Returns an error or "".
  std::string vehicleAction(const std::string& vehicle_id, const std::string& action, const std::string& who);
  void onEvent(EventSink sink);
  VehicleRuntime* vehicle(const std::string& id) const;
  const std::vector<VehicleRuntime*>& vehicles() const { return vehicles_; }
  /// The mission a vehicle is driving, if any.
  std::optional<std::int64_t> missionOf(const std::string& vehicle_id) const;

  static std::string encodeSteps(const std::vector<MissionStep>& steps);
  static std::vector<MissionStep> decodeSteps(const std::string& text);

 private:
  struct Active {
    std::int64_t mission = 0;
    std::size_t step = 0;
    std::uint64_t goal = 0;
    bool paused_offline = false;
    bool paused_operator = false;
    bool paused_error = false;
  };
  void transition(std::int64_t id, const std::string& state, const std::string& reason,
                  const std::optional<std::string>& vehicle = std::nullopt,
                  std::optional<std::int64_t> step = std::nullopt);
  void sendStep(VehicleRuntime& v, Active& a, const std::vector<MissionStep>& steps);

  db::MissionStore& store_;
  std::mutex& db_mutex_;
  std::vector<VehicleRuntime*> vehicles_;
  Clock now_;
  mutable std::mutex mutex_;  // guards active_ and sinks_
  std::map<std::string, Active> active_;  ///< by vehicle
  std::vector<EventSink> sinks_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
};

}  // namespace agv::server
