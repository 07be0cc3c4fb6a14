#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"
#include "agv/vehicle/runtime.hpp"

namespace agv::server {

/// What the server may do to a simulated site (agvd --sim), and the only way it reaches the
/// simulator: the world and its emulators stay behind it. A real site has none (nullptr).
/// Thread-safe.
class SimControl {
 public:
  virtual ~SimControl() = default;
  /// Drops a hidden box of side `size_m` centred on (x, y) into the world (not the map).
  virtual void dropBox(double x, double y, double size_m) = 0;
  /// A moving obstacle (a person) walking the closed loop `waypoints` (x, y).
  virtual void addWalker(const std::vector<std::pair<double, double>>& waypoints, double radius_m, double speed_m_s) = 0;
  /// A fault on one vehicle's emulated device for `seconds`: "disconnect", "stall", "garbage",
  /// "corrupt" (any device) or "overcurrent" (the motor board). nullopt when started, else why not.
  virtual std::optional<std::string> injectFault(const std::string& vehicle, const std::string& device,
                                                 const std::string& fault, double seconds) = 0;
  /// The vehicle (index in the site description) as the world has it: contacts and true pose.
  virtual SimContacts truth(std::size_t vehicle) = 0;
  /// The world rebuilt on a new known map (an activated map): hidden and moving obstacles go,
  /// the vehicles stay where they are.
  virtual void setMap(const planner::OccupancyGrid& known) = 0;
  /// Stops the world and its emulators (after the vehicles' loops have stopped).
  virtual void stop() = 0;
};

}  // namespace agv::server
