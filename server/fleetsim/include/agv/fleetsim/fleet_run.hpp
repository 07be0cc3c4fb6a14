#pragma once

// A deterministic fleet simulation (agv-sim fleet): a WMS sends missions to random stations, the
// real fleet manager with traffic control dispatches them, and every vehicle's real loop drives
// through its drivers and the emulators of a simulated world, all on the lockstep clock (faster
// than real time, the same run for the same seed). Figures come from the world's truth.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"
#include "agv/sim/scenario.hpp"

namespace agv::server {

struct FleetRunOptions {
  std::size_t vehicles = 0;     ///< the first N of the site's vehicles; 0 = all
  std::size_t missions = 30;
  double rate_per_min = 12.0;   ///< missions sent per simulated minute
  std::uint32_t seed = 1;       ///< the stations drawn and the devices' noise
  bool traffic = true;          ///< traffic control on (off: vehicles see each other only by laser)
  bool assign_by_cost = true;   ///< FleetTrafficConfig::assign_by_cost
  bool pass_by = false;         ///< TrafficOptions::pass_by
  double time_limit_s = 0.0;    ///< simulated; 0 = the sending time plus 600 s
  double scan_period_s = 0.04;
  double fleet_period_s = 0.1;  ///< a fleet round this often (simulated)
  /// Threads that run the vehicles' loops of a step side by side (the run is the same for any
  /// number); 0 = one per core, at most one per vehicle.
  std::size_t threads = 0;
  std::filesystem::path work_dir;  ///< where the run's database lives (removed after); empty: a temporary one
  /// About every 2 s of wall time: the simulated time and a status line.
  std::function<void(double sim_time_s, const std::string& status)> progress;
};

/// One vehicle's run: its true trail and where it waited for another.
struct FleetVehicleTrace {
  std::string name;
  std::vector<planner::Point2> trail;  ///< true poses, every 0.1 m
  std::vector<planner::Point2> waits;  ///< where each wait for another vehicle began
};

struct FleetRunResult {
  std::size_t sent = 0, completed = 0, failed = 0, cancelled = 0, unfinished = 0;
  std::map<std::string, std::size_t> failure_reasons;
  std::vector<double> mission_s;  ///< each completed mission, sent to completed (simulated s)
  std::uint64_t waits = 0;
  double max_wait_s = 0.0;
  /// The longest wait: the vehicle, whom it waited for, when it began (simulated s), where.
  std::string longest_wait_vehicle, longest_wait_for;
  double longest_wait_from_s = 0.0;
  planner::Point2 longest_wait_at;
  std::uint64_t yields = 0, parkings = 0, deadlocks_detected = 0, deadlocks_resolved = 0;
  std::uint64_t handovers = 0;  ///< missions handed over to a vehicle standing idle at their next stop
  /// Contacts in the world's truth begun while the vehicle drove: with static things, with
  /// another vehicle (each meeting once), with a moving obstacle.
  std::uint64_t collisions_static = 0, collisions_vehicle = 0, collisions_moving = 0;
  double max_tracking_error_m = 0.0;  ///< true pose against the path driven, while moving
  /// Where the largest tracking error was seen: the vehicle, the simulated time, the true pose.
  struct TrackingPeak {
    std::string vehicle;
    double t_s = 0.0;
    planner::Point2 at;
  } max_tracking_at;
  /// Metres driven against the direction of a one-way aisle (true poses inside its rectangle).
  double one_way_against_m = 0.0;
  std::vector<double> scan_to_command_ms;
  /// Choosing a vehicle for a mission (wall ms): the median and p99 over the run's last 4096, the max.
  double assign_p50_ms = 0.0, assign_p99_ms = 0.0, assign_max_ms = 0.0;
  /// ... and the fleet worker's CPU ms for it (the work, whatever else the machine runs).
  double assign_cpu_p50_ms = 0.0, assign_cpu_p99_ms = 0.0, assign_cpu_max_ms = 0.0;
  double simulated_s = 0.0, wall_s = 0.0;
  double first_sent_s = 0.0, last_ended_s = 0.0;
  std::vector<FleetVehicleTrace> vehicles;
  std::string error;  ///< the run could not start (devices not up); empty otherwise
};

/// Runs the fleet simulation of `scenario` (its map, stations, parking, zones and vehicles).
/// Throws std::invalid_argument on options the site cannot serve (no stations, too few vehicles).
FleetRunResult runFleet(const sim::Scenario& scenario, const FleetRunOptions& options);

}  // namespace agv::server
