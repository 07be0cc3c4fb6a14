#include "agv/vehicle/vehicle_config.hpp"

namespace agv::server {

AgentConfig agentConfigFor(const VehicleBody& body, const planner::OccupancyGrid& map, planner::Algorithm algorithm,
                           double blocked_timeout_s) {
  AgentConfig c;
  c.motor.geometry.wheel_radius_m = body.wheel_radius_m;
  c.motor.geometry.gear_ratio = body.gear_ratio;
  c.motor.accel_ms = 200;
  c.motor.decel_ms = 200;
  c.map = map;
  c.algorithm = algorithm;
  c.mapper.mount_x_m = body.scanner_x_m;
  c.mapper.inflation.inscribed_radius_m = 0.55;  // >= half width + half a cell diagonal
  c.mapper.inflation.inflation_radius_m = 1.2;
  c.follower.max_speed_m_s = body.max_speed_m_s;
  c.follower.wheel_base_m = body.wheel_base_m;
  c.localization.wheel_base_m = body.wheel_base_m;
  c.vehicle_half_width_m = body.width_m / 2;
  c.vehicle_half_length_m = body.length_m / 2;
  c.blocked_timeout_s = blocked_timeout_s;
  return c;
}

}  // namespace agv::server
