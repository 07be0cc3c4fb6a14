#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <stop_token>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "agv/db/mission_store.hpp"
#include "agv/planner/running_stats.hpp"
#include "agv/devices/io/worker.hpp"
#include "agv/server/site.hpp"
#include "agv/server/site_map.hpp"
#include "agv/server/traffic.hpp"
#include "agv/vehicle/fleet_vehicle.hpp"

namespace agv::server {

/// One step of a mission: a goal pose (metres, radians) and the station it came from, if any.
struct MissionStep {
  double x = 0.0, y = 0.0, theta = 0.0;
  std::optional<std::string> station;
};

/// How the fleet keeps its vehicles apart (traffic.hpp) and where idle vehicles go.
struct FleetTrafficConfig {
  bool enabled = true;
  TrafficOptions options;
  /// Parking spots: an idle vehicle goes to the nearest free one after `park_after_s` idle.
  std::vector<planner::Pose2> parking;
  double park_after_s = 20.0;
  /// A vehicle that yielded resumes its mission once the one it yielded to no longer needs its
  /// place, or after this long.
  double yield_timeout_s = 60.0;
  /// A mission paused because its vehicle went offline is queued again for another vehicle after
  /// this long (0: it waits for its vehicle).
  double reassign_offline_after_s = 60.0;
  /// How assignment ranks idle vehicles for a mission. true (the default): by the path's cost
  /// (the graded floor weighed) plus the expected waiting, from a search back from the goal that
  /// stops once no vehicle not reached yet could beat the best (SiteMap::cheapestTo): well under
  /// a millisecond a mission on hall20's 20 vehicles. false: by the metres of each one's path
  /// from one whole field searched back from the goal (SiteMap::routesTo), 5-10x the work: a
  /// field of the whole map each time the site map has changed (docs/simulation.md).
  bool assign_by_cost = true;
};

/// Traffic control as a site file declares it (parking spots, single-vehicle zones).
FleetTrafficConfig trafficConfigFor(const SiteDescription& site, bool enabled = true);

/// What traffic control says of a vehicle now (the API's vehicle JSON `traffic`).
struct TrafficView {
  TrafficState state = TrafficState::Free;
  std::optional<std::string> waiting_for;
  std::vector<planner::Cell> claimed_cells;
};

/// The traffic figures since the fleet started (/metrics).
struct TrafficCounters {
  std::uint64_t waits = 0, yields = 0, parkings = 0, deadlocks_detected = 0, deadlocks_resolved = 0;
  std::uint64_t handovers = 0;  ///< missions handed over to a vehicle standing idle at their next stop
  double max_wait_s = 0.0;
  /// The longest wait so far: who waited, for whom (when the wait began), from when (the fleet's
  /// clock, seconds) and where it stood.
  struct Wait {
    std::string vehicle, waiting_for;
    double from_s = 0.0;
    planner::Point2 at;
  } longest_wait;
};

/// The missions of a site driven by its vehicles. The fleet is told, not polled: submit() stores a
/// mission and wakes the fleet's worker; a vehicle's listener wakes it when a goal ends or its state
/// changes; cancel() and the operator's actions act at once. The database is written (every change
/// of a mission one transaction, before anyone hears of it), never read as a mailbox: the queue
/// lives here, loaded from the database only when the fleet starts (interrupted missions queued
/// again). The queue goes by priority, then deadline, then age; a mission goes to the idle vehicle
/// with the shortest path to its step on the site map (one cost field per vehicle, cached), or the
/// vehicle named. A mission pauses while its vehicle is offline, paused or in error.
class FleetManager {
 public:
  using Clock = std::function<std::int64_t()>;  ///< Unix time in ms
  using EventSink = std::function<void(const db::MissionEvent&, const db::Mission&)>;

  FleetManager(db::MissionStore& store, SiteMap& site, std::vector<FleetVehicle*> vehicles, Clock now,
               FleetTrafficConfig traffic = {});
  ~FleetManager();
  FleetManager(const FleetManager&) = delete;
  FleetManager& operator=(const FleetManager&) = delete;

  /// Loads what the database holds unfinished (queued again, with an event saying so), then runs
  /// rounds in a worker: at once when told, and every 100 ms for the vehicles' links.
  void start();
  void stop();
  /// One round: the vehicles' news for the missions they drive, then assignments. Public for
  /// tests, which drive the fleet round by round without the worker.
  void tick();
  /// Loads the unfinished missions as start() does, without starting the worker (tests).
  void recover();

  /// Stores a new mission (queued) and queues it. With an idempotency key, a replay or a
  /// conflicting reuse returns the first mission and queues nothing (see MissionStore::create).
  /// Throws db::DbError when the database refuses the write (nothing is queued then).
  std::pair<db::Mission, db::CreateOutcome> submit(db::Mission m, const std::optional<std::string>& idempotency_key = std::nullopt,
                                                   std::string_view request_hash = {});
  /// Cancels a mission; false if it is unknown or final already.
  bool cancel(std::int64_t id, const std::string& reason);
  /// Operator actions on a vehicle: pause, resume, stop, resetError. Returns what was wrong, or
  /// nullopt when done.
  std::optional<std::string> vehicleAction(const std::string& vehicle_id, const std::string& action, const std::string& who);
  void onEvent(EventSink sink);
  FleetVehicle* vehicle(const std::string& id) const;
  const std::vector<FleetVehicle*>& vehicles() const { return vehicles_; }
  /// The mission a vehicle is driving, if any.
  std::optional<std::int64_t> missionOf(const std::string& vehicle_id) const;
  SiteMap& siteMap() { return site_; }
  const SiteMap& siteMap() const { return site_; }
  /// Missions waiting for a vehicle.
  std::size_t queued() const;
  /// Every mission not final, as an operator reads it ("agv-1 (mission 5)", "mission 6, queued
  /// for agv-2"), taken under one lock: a mission being assigned is in the queue until it is
  /// driven, so none falls between the two.
  std::vector<std::string> unfinished() const;
  /// Rounds run so far, and rounds whose work threw (logged, counted; the next round retries).
  std::uint64_t rounds() const;
  std::uint64_t failedRounds() const;
  /// Where a round that threw is reported (default: stderr).
  void onError(std::function<void(const std::string&)> log);
  /// Wakes the worker for a round now.
  void wake();

  /// Traffic control's view of a vehicle (free, no claims when traffic control is off).
  TrafficView traffic(const std::string& vehicle_id) const;
  TrafficCounters trafficCounters() const;
  /// How long choosing a vehicle for a mission took (the candidates' paths and expected waiting,
  /// not the database's writes): over the last 4096 missions assigned, and the count since start.
  /// Wall time (the latency, with whatever else the machine runs) and the fleet worker's own CPU
  /// time (the work itself: a loaded machine does not change it).
  struct AssignTimes {
    std::uint64_t count = 0;
    double p50_ms = 0.0, p99_ms = 0.0, max_ms = 0.0;
    double cpu_p50_ms = 0.0, cpu_p99_ms = 0.0, cpu_max_ms = 0.0;
  };
  AssignTimes assignTimes() const;
  bool trafficEnabled() const { return traffic_config_.enabled; }

  static std::string encodeSteps(const std::vector<MissionStep>& steps);
  static std::vector<MissionStep> decodeSteps(const std::string& text);

 private:
  struct Queued {
    std::int64_t mission = 0;
    std::int64_t priority = 0;
    std::optional<std::int64_t> deadline_ms;
    std::optional<std::string> requested_vehicle;
    std::vector<MissionStep> steps;
    std::size_t step = 0;
  };
  /// A vehicle out of another's way: where to, for whom, from where (the cells it left).
  struct Yield {
    std::uint64_t goal = 0;
    std::string to;
    std::int64_t priority = 0;  ///< inherited from the one it yields to
    std::vector<std::size_t> from_cells;
    std::int64_t since_ms = 0;  ///< when it began yielding to `to` (kept when re-placed)
    std::int64_t placed_ms = 0;  ///< when it was sent to its present place aside
    /// Its way aside leads through others (they make way in turn): its planner keeps off only
    /// the one it yields to.
    bool through = false;
    /// It stands aside for `to` to drive round it: where `to`'s centre may not go meanwhile
    /// (TrafficDecision::pass_cells), obstacles for its planner. Empty otherwise.
    std::vector<std::size_t> pass_cells;
    /// It backs off for `to` to leave a dead end (TrafficDecision::way_out): it lasts while `to`
    /// has a goal, even before `to` has a path.
    bool way_out = false;
  };
  /// A move of a vehicle without a mission: out of the way, or to a parking spot.
  struct Move {
    std::uint64_t goal = 0;
    bool parking = false;
    std::optional<Yield> yield;
    planner::Pose2 target;
    std::int64_t since_ms = 0;
  };
  struct Active {
    std::int64_t mission = 0;
    std::int64_t priority = 0;
    std::optional<Yield> yield;
    std::vector<MissionStep> steps;
    std::size_t step = 0;
    std::uint64_t goal = 0;
    bool paused_offline = false;
    std::int64_t offline_since_ms = 0;
    std::optional<std::int64_t> deadline_ms;
    std::optional<std::string> requested_vehicle;
    bool paused_operator = false;
    bool paused_error = false;
  };
  /// Writes a transition and tells the sinks; false when the mission was final already.
  bool transition(std::int64_t id, db::MissionState state, const std::string& reason,
                  const std::optional<std::string>& vehicle = std::nullopt,
                  std::optional<std::int64_t> step = std::nullopt);
  void enqueue(const db::Mission& m);
  void driveActive();
  /// A mission whose next stop is where another vehicle stands idle (within 0.5 m) goes to that
  /// one: it is there already, and would be in the way there (in a dead end it would have to
  /// drive out for the other to drive in). The one that was on its way stops and is free for the
  /// next. Not a mission that names its vehicle, nor one whose vehicle makes way meanwhile.
  void handOver();
  void assign();
  /// Expected waiting in assignment: the cells near the rest of every busy vehicle's way (not
  /// one of `idle`), with the way's direction there; and the metres of a route (cells) that run
  /// against such a way (head-on: it waits there till that vehicle has passed).
  using Ways = std::unordered_map<std::uint64_t, planner::Point2>;
  static std::uint64_t cellKey(planner::Cell c) {
    return static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.x)) << 32 | static_cast<std::uint32_t>(c.y);
  }
  Ways busyWays(const std::vector<FleetVehicle*>& idle) const;
  double headOnMetres(const std::vector<planner::Cell>& cells, const Ways& ways, double resolution_m) const;
  /// Traffic control's round: claims settled, limits and the others' footprints to every
  /// vehicle, yields and parking started and ended.
  void settleTraffic();
  void run(std::stop_token stop);

  db::MissionStore& store_;
  SiteMap& site_;
  std::vector<FleetVehicle*> vehicles_;
  Clock now_;
  mutable std::mutex mutex_;  // queue_, active_, sinks_, counters
  std::vector<Queued> queue_;              ///< in the order of service
  std::map<std::string, Active> active_;  ///< by vehicle
  std::vector<EventSink> sinks_;
  std::function<void(const std::string&)> error_log_;
  std::uint64_t rounds_ = 0, failed_rounds_ = 0;
  std::mutex round_mutex_;  ///< one round at a time (worker, tests)
  std::mutex wake_mutex_;
  std::condition_variable_any wake_cv_;
  bool woken_ = false;
  FleetTrafficConfig traffic_config_;
  std::optional<TrafficControl> traffic_;  ///< only the round touches it
  std::uint64_t traffic_grid_version_ = ~std::uint64_t{0};
  std::map<std::string, Move> moves_;                 ///< under mutex_
  std::map<std::string, TrafficView> traffic_views_;  ///< under mutex_
  /// (yielder, the one it yielded to) -> until when (ms): a yield that ended without getting the
  /// yielder out of the other's way. Traffic control asks the other to make way next time.
  std::map<std::pair<std::string, std::string>, std::int64_t> failed_yields_;
  std::map<std::string, std::int64_t> idle_since_ms_, waiting_since_ms_;  ///< the round's
  std::map<std::string, std::string> waiting_for_at_start_;  ///< whom each wait was for when it began
  std::vector<std::vector<std::string>> deadlocks_;   ///< the round's: cycles seen last round
  TrafficCounters counters_;                          ///< under mutex_
  planner::RunningStats assign_ms_;                   ///< under mutex_
  planner::RunningStats assign_cpu_ms_;               ///< under mutex_
  devices::io::Worker worker_;
};

}  // namespace agv::server
