#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "agv/devices/link.hpp"
#include "agv/planner/occupancy_grid.hpp"
#include "agv/planner/planner.hpp"
#include "agv/vehicle/agent.hpp"
#include "agv/sim/scenario.hpp"
#include "agv/sim/site.hpp"

namespace agv::server {

struct SimRunOptions {
  /// false: a fixed-step lockstep clock (the world waits for every loop to answer its scan, so a
  /// run goes as fast as the machine allows and is the same for the same seed). true: wall clock.
  bool realtime = false;
  planner::Algorithm algorithm = planner::Algorithm::DStarLite;
  std::uint32_t seed = 1;
  double scan_period_s = 0.04;  ///< the LMS151 at 25 Hz
  /// Called before every step of the loops with the run's time (the world's in lockstep; from
  /// the first vehicle's thread in real time): a test injects faults or drops boxes here.
  std::function<void(double t_s, sim::Site& site)> on_step;
  /// New goals under way, as a dispatcher redirects a vehicle: at `at_s` (lockstep only) the
  /// vehicle's loop is given `goal` in place of the one it drives to.
  struct GoalChange {
    double at_s = 0.0;
    std::size_t vehicle = 0;
    std::optional<planner::Pose2> goal;  ///< none: halted (the goal dropped), as a cancel does
  };
  std::vector<GoalChange> goal_changes;
  /// The loops' fault reactions and link changes, as they happen (time on the run's clock).
  std::function<void(std::size_t vehicle, double t_s, const std::string& line)> log;
  /// Called about every 2 s of wall time with the simulated time and the vehicles' states.
  std::function<void(double sim_time_s, const std::string& status)> progress;
};

/// A contact of a vehicle's footprint with something in the world.
struct ContactEvent {
  double t_s = 0.0;
  planner::Pose2 pose;      ///< the vehicle's true pose then
  std::string with;         ///< "static", "moving" or "vehicle"
  bool counted = false;     ///< a collision (driven into), else struck while standing or from the side
};

/// The vehicle as the world has it, and as its loop commanded it, at one step of the run.
struct TruthSample {
  double t_s = 0.0;
  planner::Pose2 pose;           ///< the true pose
  double speed_m_s = 0.0;        ///< the true forward speed, from the wheels
  double commanded_m_s = 0.0;    ///< what the loop commands now
  std::vector<std::string> alarms;  ///< the loop's alarm codes now
  std::string state;             ///< the loop's state
};

/// The vehicle that actually drove, measured from the world's truth at every step (not from the
/// loop's own estimate): the true pose's distance to the path being driven (the path the
/// follower holds at that step, only while moving along it), the true pose's distance to the
/// estimated one, and the true pose at arrival against the goal.
struct TruthFigures {
  double max_cross_track_m = 0.0, rms_cross_track_m = 0.0;
  double max_localization_error_m = 0.0, rms_localization_error_m = 0.0;
  double goal_error_m = 0.0, goal_heading_error_rad = 0.0;  ///< at arrival; 0 if never arrived
  std::size_t cross_track_samples = 0, localization_samples = 0;
};

/// What happened to one vehicle of a run, measured against ground truth.
struct VehicleRunResult {
  std::string name;
  bool reached_goal = false;
  std::string failure_reason;   ///< empty when reached
  std::size_t collisions = 0;   ///< contacts of the footprint while the wheels turned
  std::size_t moving_obstacle_collisions = 0;  ///< those of them with a moving obstacle ahead
  /// Contacts the vehicle did not drive into: standing, or a moving obstacle (which does not
  /// avoid vehicles) coming in from the side or from behind.
  std::size_t struck_while_stopped = 0;
  std::vector<ContactEvent> contacts;  ///< every contact, when and where
  bool stopped_at_end = true;   ///< the wheels stood still when the run ended
  std::uint64_t replans = 0, plans_from_scratch = 0, emergency_stops = 0;
  /// The truth's cross-track error (TruthFigures): the executed path against the planned one.
  double max_tracking_error_m = 0.0, rms_tracking_error_m = 0.0;
  /// The follower's own view: its estimated pose against the path it follows.
  double estimated_max_tracking_error_m = 0.0, estimated_rms_tracking_error_m = 0.0;
  TruthFigures truth_figures;
  /// Whether the scanner found, on the first planned path's cells, an obstacle the known map
  /// did not have (a hidden obstacle met), and the re-plans after it.
  bool met_hidden_obstacle = false;
  std::uint64_t replans_after_meeting = 0;
  double path_length_m = 0.0;
  double duration_s = 0.0;      ///< simulated time until arrival or the end
  std::vector<double> replan_us, scan_to_command_us;
  std::vector<planner::Point2> trail;                ///< executed path (true poses)
  std::vector<planner::Point2> planned;              ///< the last planned path
  std::vector<std::pair<double, double>> tracking;   ///< (time s, cross-track error m)
  planner::OccupancyGrid sensed;                     ///< the map with what the scanner found
  std::vector<TruthSample> truth;                    ///< every step of the run
};

struct SimRunResult {
  std::vector<VehicleRunResult> vehicles;
  double sim_time_s = 0.0;
  double wall_time_s = 0.0;
  bool realtime = false;
};

/// The clocks of a lockstep run: the loops' clock is the world's time (frozen while the links
/// come up); the drivers' link clock is the wall clock while connecting, then the world's time
/// from there on, so that reconnect backoff and reply timeouts replay alike. Not thread-safe:
/// the run's one thread reads and sets it.
class LockstepClocks {
 public:
  LockstepClocks();
  double simTime() const { return sim_time_; }
  void setSimTime(double t) { sim_time_ = t; }
  /// The links are up: from now the link clock follows the world's time.
  void connected();
  std::function<double()> loopClock();
  devices::LinkClock linkClock();

 private:
  std::chrono::steady_clock::time_point origin_;
  double sim_time_ = 0.0, link_offset_s_ = 0.0;
  bool connecting_ = true;
};

/// A loop's configuration for a lockstep run on `clocks`: it polls its drivers (the world waits
/// for it), on the run's clocks, with every fix waited for.
void makeLockstep(AgentConfig& config, LockstepClocks& clocks);

/// Runs every vehicle of `scenario` from its start to its goal with the real loop (drivers over
/// loopback to the emulators of a simulated site) and measures the runs against ground truth.
SimRunResult runScenario(const sim::Scenario& scenario, const SimRunOptions& options);

/// The agent configuration for a simulated vehicle of `scenario` (device endpoints filled in by
/// the caller): the map, the mapper's inflation, the follower's limits, wheel geometry.
AgentConfig simAgentConfig(const sim::Scenario& scenario, std::size_t vehicle, planner::Algorithm algorithm);

}  // namespace agv::server
