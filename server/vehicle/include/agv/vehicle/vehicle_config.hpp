#pragma once

#include "agv/planner/occupancy_grid.hpp"
#include "agv/planner/planner.hpp"
#include "agv/vehicle/agent.hpp"

namespace agv::server {

/// A vehicle's body and drive as its loop needs them, the same for a real vehicle and a
/// simulated one: the footprint, the wheels and gear, where the scanner sits, how fast it may go.
struct VehicleBody {
  double length_m = 0.8;
  double width_m = 0.6;
  double wheel_base_m = 0.5;
  double wheel_radius_m = 0.1;
  double gear_ratio = 10.0;
  double scanner_x_m = 0.3;  ///< the LMS151 on the centre line, this far ahead of the axle
  double max_speed_m_s = 0.8;
};

/// The loop's configuration for a vehicle of `body` on the known `map` (device endpoints are
/// the caller's): the mapper's inflation, the follower's limits, wheel geometry, motor ramps.
AgentConfig agentConfigFor(const VehicleBody& body, const planner::OccupancyGrid& map, planner::Algorithm algorithm,
                           double blocked_timeout_s);

}  // namespace agv::server
