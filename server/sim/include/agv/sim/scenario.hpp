#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"
#include "agv/server/site.hpp"
#include "agv/devices/emulators/fault.hpp"
#include "agv/sim/site.hpp"
#include "agv/sim/world.hpp"
#include "agv/vehicle/vehicle_config.hpp"

namespace agv::sim {

/// A bad scenario or site file; the message names the file and the key.
struct ScenarioError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// A named pose on the site (where missions go).
struct Station {
  std::string name;
  SimPose pose;
};

struct VehicleSpec {
  std::string name;
  VehicleParams params;
  SimPose start;
  std::optional<SimPose> goal;  ///< what `agv-sim run` drives to; a site may have none
  double max_speed_m_s = 0.8;
};

/// A mission a scripted WMS sends in a fleet simulation (agv-sim fleet): at `at_s` simulated
/// seconds, to a station, for a vehicle or any.
struct ScriptedMission {
  double at_s = 0.0;
  std::string station;
  std::optional<std::string> vehicle;
  std::int64_t priority = 0;
};

/// A device fault of a fleet simulation: at `at_s`, on `vehicle`'s `device` ("lms151", "nav200",
/// "motor"), `fault` ("stall", "disconnect", "garbage", "corrupt") for `seconds`.
struct ScriptedFault {
  double at_s = 0.0;
  std::string vehicle;
  Device device = Device::Lms151;
  devices::emulators::Fault fault = devices::emulators::Fault::Stall;
  double seconds = 1.0;
};

/// The noise of the simulated sensors.
struct NoiseSpec {
  double nav200_position_m = 0.003;
  double nav200_heading_rad = 0.002;
  double nav200_dropout = 0.0;
};

/// A simulated site or scenario: the vehicles' known map (e.g. 30 cm cells), the ground truth at
/// a finer resolution (the known map subdivided, plus hidden boxes and moving obstacles that the
/// map does not have), NAV200 reflectors, vehicles with their start poses and goals, stations.
/// Read from the JSON format of docker/scenarios/ (server/scenario_file.hpp) or generated from a seed.
struct Scenario {
  std::string description;
  planner::OccupancyGrid known;
  int truth_subdivision = 6;
  std::vector<HiddenBox> boxes;
  std::vector<MovingObstacle> moving;
  std::vector<Point2> reflectors;
  std::vector<VehicleSpec> vehicles;
  std::vector<Station> stations;
  /// Traffic control's parking spots and single-vehicle zones (as the site file has them).
  std::vector<server::SiteStation> parking;
  std::vector<server::SiteZone> zones;
  /// A fleet simulation's script ("fleetMissions", "fleetFaults"): when given, agv-sim fleet
  /// sends these instead of random missions.
  std::vector<ScriptedMission> fleet_missions;
  std::vector<ScriptedFault> fleet_faults;
  NoiseSpec noise;
  double timeout_s = 180.0;          ///< simulated time for `agv-sim run`
  double blocked_timeout_s = 10.0;   ///< no path this long: the vehicle gives up
  /// Generated scenarios only: whether a path to every goal exists (with margin) in the truth.
  std::optional<bool> expect_reachable;
};

/// What a seeded random scenario contains.
struct RandomScenarioOptions {
  double width_m = 15.0;
  double height_m = 10.0;
  int machines = 7;         ///< known rectangular obstacles (machines, racks)
  int hidden_boxes = 2;     ///< unknown boxes, placed on the vehicle's first planned path
  int moving = 1;           ///< unknown discs crossing that path
  bool unreachable = false; ///< wall the goal in with hidden boxes: no path exists
  double max_speed_m_s = 0.8;
};
/// A scenario drawn from `seed` (same seed, same scenario): a walled floor with machines, one
/// vehicle with a start and a goal at least 5 m apart, hidden boxes on its path and a person
/// crossing it, reflectors along the walls. `expect_reachable` says whether a path exists.
Scenario randomScenario(std::uint32_t seed, const RandomScenarioOptions& options = {});

/// The body and drive of a simulated vehicle, as its loop is configured (server::agentConfigFor).
server::VehicleBody vehicleBody(const VehicleSpec& vehicle);

/// The site options of a scenario's world: its NAV200 noise from `scenario.noise`, seeded with
/// `seed`; `lockstep` for a fixed-step run.
SiteOptions siteOptions(const Scenario& scenario, std::uint64_t seed, bool lockstep);
/// The ground truth of a scenario with its vehicles at their start poses.
World buildWorld(const Scenario& scenario);
/// The truth grid of a known map: each cell `subdivision` times finer, obstacles where the map
/// has them (inscribed or lethal), free elsewhere.
OccupancyGrid truthGrid(const OccupancyGrid& known, int subdivision);

/// Reflectors every `spacing_m` along the inner face of a map's outer wall (one cell thick).
std::vector<Point2> borderReflectors(const planner::OccupancyGrid& known, double spacing_m = 4.0);

}  // namespace agv::sim
