#include "agv/fleetsim/fleet_run.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cmath>
#include <exception>
#include <memory>
#include <mutex>
#include <random>
#include <stdexcept>
#include <thread>

#include "agv/db/database.hpp"
#include "agv/db/mission_store.hpp"
#include "agv/planner/inflation.hpp"
#include "agv/planner/path_follower.hpp"
#include "agv/server/fleet.hpp"
#include "agv/server/site_map.hpp"
#include "agv/sim/runner.hpp"
#include "agv/sim/sim_control.hpp"
#include "agv/sim/site.hpp"
#include "agv/vehicle/runtime.hpp"

namespace agv::server {

namespace {

using WallClock = std::chrono::steady_clock;
namespace fs = std::filesystem;

/// The run's database: a fresh file, removed with its journal when the run ends.
struct RunDatabase {
  fs::path file;
  std::unique_ptr<db::Database> database;
  std::unique_ptr<db::MissionStore> missions;
  explicit RunDatabase(const fs::path& dir) {
    static int runs = 0;
    const fs::path base = dir.empty() ? fs::temp_directory_path() : dir;
    fs::create_directories(base);
    file = base / ("agv-sim-fleet-" + std::to_string(::getpid()) + "-" + std::to_string(++runs) + ".db");
    remove();
    database = std::make_unique<db::Database>(file);
    missions = std::make_unique<db::MissionStore>(*database);
  }
  ~RunDatabase() {
    missions.reset();
    database.reset();
    remove();
  }
  RunDatabase(const RunDatabase&) = delete;
  RunDatabase& operator=(const RunDatabase&) = delete;
  void remove() const {
    std::error_code ec;
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) fs::remove(fs::path(file.string() + suffix), ec);
  }
};

/// Runs `fn(i)` for every i below n on a few threads, the caller's among them, and returns when
/// every call has. The vehicles' loops of one lockstep step are independent of each other (each
/// talks to its own emulators, the world stands still meanwhile), so running them side by side
/// changes when they run, not what they compute. The first exception a call throws is rethrown.
class StepPool {
 public:
  explicit StepPool(std::size_t threads) {
    for (std::size_t k = 1; k < threads; ++k) helpers_.emplace_back([this](std::stop_token stop) { serve(stop); });
  }
  ~StepPool() {
    {
      // Under the lock: a helper between its wait's check and its sleep would miss the wake.
      std::lock_guard lock(mutex_);
      for (auto& h : helpers_) h.request_stop();
    }
    wake_.notify_all();
  }
  StepPool(const StepPool&) = delete;
  StepPool& operator=(const StepPool&) = delete;

  void run(std::size_t n, const std::function<void(std::size_t)>& fn) {
    if (helpers_.empty() || n < 2) {
      for (std::size_t i = 0; i < n; ++i) fn(i);
      return;
    }
    {
      std::lock_guard lock(mutex_);
      fn_ = &fn;
      n_ = n;
      next_ = 0;
      busy_ = helpers_.size();
      error_ = nullptr;
      ++round_;
    }
    wake_.notify_all();
    work();
    std::unique_lock lock(mutex_);
    done_.wait(lock, [&] { return busy_ == 0; });
    fn_ = nullptr;
    if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
  }

 private:
  void work() {
    for (std::size_t i = next_.fetch_add(1); i < n_; i = next_.fetch_add(1)) {
      try {
        (*fn_)(i);
      } catch (...) {
        std::lock_guard lock(mutex_);
        if (!error_) error_ = std::current_exception();
      }
    }
  }
  void serve(const std::stop_token& stop) {
    std::uint64_t seen = 0;
    while (true) {
      {
        std::unique_lock lock(mutex_);
        wake_.wait(lock, [&] { return stop.stop_requested() || round_ != seen; });
        if (stop.stop_requested()) return;
        seen = round_;
      }
      work();
      std::lock_guard lock(mutex_);
      if (--busy_ == 0) done_.notify_one();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_, done_;
  const std::function<void(std::size_t)>* fn_ = nullptr;
  std::size_t n_ = 0, busy_ = 0;
  std::atomic<std::size_t> next_{0};
  std::uint64_t round_ = 0;
  std::exception_ptr error_;
  std::vector<std::jthread> helpers_;  ///< last: they stop before the state they use goes
};

}  // namespace

FleetRunResult runFleet(const sim::Scenario& scenario, const FleetRunOptions& o) {
  if (scenario.stations.empty()) throw std::invalid_argument("the site has no stations to send missions to");
  if (o.vehicles > scenario.vehicles.size()) {
    throw std::invalid_argument("--vehicles " + std::to_string(o.vehicles) + ": the site has only " +
                                std::to_string(scenario.vehicles.size()) + " vehicles");
  }
  if (!(o.rate_per_min > 0)) throw std::invalid_argument("--rate must be above 0 missions per minute");
  sim::Scenario sc = scenario;
  if (o.vehicles > 0) sc.vehicles.resize(o.vehicles);
  const std::size_t n = sc.vehicles.size();
  const double send_every_s = 60.0 / o.rate_per_min;
  double last_send_s = send_every_s * static_cast<double>(o.missions);
  for (const auto& m : sc.fleet_missions) last_send_s = std::max(last_send_s, m.at_s);
  const double limit_s = o.time_limit_s > 0 ? o.time_limit_s : last_send_s + 600.0;

  sim::Site site(sim::buildWorld(sc), sim::siteOptions(sc, o.seed, true));
  const auto endpoints = site.start();

  LockstepClocks clocks;
  std::vector<std::unique_ptr<VehicleRuntime>> runtimes;
  std::vector<FleetVehicle*> fleet_vehicles;
  std::unique_ptr<SiteMap> site_map;
  for (std::size_t i = 0; i < n; ++i) {
    AgentConfig c = simAgentConfig(sc, i, planner::Algorithm::DStarLite);
    c.lms151.endpoint = endpoints[i].lms151;
    c.nav200.endpoint = endpoints[i].nav200;
    c.motor.endpoint = endpoints[i].motor;
    makeLockstep(c, clocks);
    if (!site_map) {
      planner::CostOptions cost;
      cost.cost_weight = c.cost_weight;
      site_map = std::make_unique<SiteMap>(planner::Inflator(c.mapper.inflation, c.map.resolution()).inflate(c.map), cost);
    }
    runtimes.push_back(std::make_unique<VehicleRuntime>(sc.vehicles[i].name, std::move(c)));
    runtimes.back()->startStepped();
    fleet_vehicles.push_back(runtimes.back().get());
  }

  FleetRunResult result;
  const std::size_t threads =
      o.threads > 0 ? o.threads : std::max<std::size_t>(1, std::min<std::size_t>(n, std::thread::hardware_concurrency()));
  StepPool pool(threads);
  const auto wall0 = WallClock::now();
  const auto stopAll = [&] {
    for (auto& r : runtimes) r->stop();
    site.stop();
  };
  // Connect with the world frozen: every link up, localised, and each scanner's last scan taken.
  while (true) {
    site.triggerScans();
    bool ready = true;
    for (std::size_t i = 0; i < n; ++i) {
      runtimes[i]->cycle(std::chrono::milliseconds(200), std::chrono::milliseconds(500));
      const VehicleAgent& a = runtimes[i]->agent();
      ready = ready && a.linksUp() && a.localizationStatus().initialised && a.scansReceived() == site.lms151(i).scansSent() &&
              !site.lms151(i).scanPending();
    }
    if (ready) break;
    if (WallClock::now() - wall0 > std::chrono::seconds(30)) {
      result.error = "the simulated devices did not come up within 30 s";
      stopAll();
      return result;
    }
  }
  site.reseed(o.seed);
  clocks.connected();
  for (auto& r : runtimes) r->agent().restart();

  RunDatabase db(o.work_dir);
  const std::int64_t epoch_ms = 1'800'000'000'000;  // the run's missions are stamped from here
  const auto now_ms = [&] { return epoch_ms + static_cast<std::int64_t>(std::llround(clocks.simTime() * 1000.0)); };
  FleetTrafficConfig traffic = trafficConfigFor(sim::siteDescription(sc, "fleet"), o.traffic);
  traffic.assign_by_cost = o.assign_by_cost;
  traffic.options.pass_by = o.pass_by;
  FleetManager fleet(*db.missions, *site_map, fleet_vehicles, now_ms, traffic);
  fleet.recover();
  std::map<std::int64_t, double> sent_at;
  std::size_t ended = 0;
  fleet.onEvent([&](const db::MissionEvent& e, const db::Mission& m) {
    const auto state = db::parseMissionState(e.state);
    if (!state || !db::isFinal(*state)) return;
    ++ended;
    result.last_ended_s = clocks.simTime();
    if (*state == db::MissionState::Completed) {
      ++result.completed;
      result.mission_s.push_back(clocks.simTime() - sent_at[m.id]);
    } else if (*state == db::MissionState::Failed) {
      ++result.failed;
      ++result.failure_reasons[e.reason];
    } else {
      ++result.cancelled;
    }
  });

  // The WMS: M missions to stations drawn from the seed, one every 60 / R simulated seconds, or
  // the site's script.
  std::mt19937 draw(o.seed);
  std::uniform_int_distribution<std::size_t> pick(0, sc.stations.size() - 1);
  const bool scripted = !sc.fleet_missions.empty();
  const std::size_t total = scripted ? sc.fleet_missions.size() : o.missions;
  const auto send = [&] {
    db::Mission m;
    const sim::Station* st = &sc.stations[0];
    if (scripted) {
      const sim::ScriptedMission& sm = sc.fleet_missions[result.sent];
      for (const auto& s2 : sc.stations) {
        if (s2.name == sm.station) st = &s2;
      }
      m.requested_vehicle = sm.vehicle;
      m.priority = sm.priority;
    } else {
      st = &sc.stations[pick(draw)];
    }
    m.steps = FleetManager::encodeSteps({MissionStep{st->pose.x, st->pose.y, st->pose.theta, st->name}});
    const auto created = fleet.submit(m).first;
    sent_at[created.id] = clocks.simTime();
    if (result.sent == 0) result.first_sent_s = clocks.simTime();
    ++result.sent;
  };

  result.vehicles.resize(n);
  std::vector<planner::Point2> last_truth(n);
  // Where each vehicle was last found on the path it drives (and which path that was, by its
  // size and ends): the next step looks near there instead of along the whole path.
  struct OnPath {
    std::size_t size = 0, segment = 0;
    planner::Point2 front, back;
  };
  std::vector<OnPath> on_path(n);
  site.withWorld([&](sim::World& world) {
    for (std::size_t i = 0; i < n; ++i) last_truth[i] = {world.vehicles()[i].pose.x, world.vehicles()[i].pose.y};
  });
  // Against a one-way aisle: a step of the true pose with both ends inside it, backwards along it.
  const auto against = [&](planner::Point2 a, planner::Point2 b) {
    double m = 0.0;
    for (const auto& z : sc.zones) {
      if (z.type != SiteZone::Type::OneWay) continue;
      const auto inside = [&](planner::Point2 p) { return p.x >= z.min.x && p.x <= z.max.x && p.y >= z.min.y && p.y <= z.max.y; };
      if (inside(a) && inside(b)) m += std::max(0.0, -((b.x - a.x) * z.direction.x + (b.y - a.y) * z.direction.y));
    }
    return m;
  };
  std::vector<bool> was_waiting(n, false);
  std::vector<sim::ContactCounts> contacts_before(n);
  std::vector<std::uint64_t> s2c_seen(n, 0);
  for (std::size_t i = 0; i < n; ++i) result.vehicles[i].name = sc.vehicles[i].name;
  double next_send = 0.0, next_round = 0.0, settle_until = -1.0;
  std::size_t next_fault = 0;
  auto last_progress = wall0;
  while (clocks.simTime() < limit_s && (settle_until < 0 || clocks.simTime() < settle_until)) {
    site.advance(o.scan_period_s);
    clocks.setSimTime(site.time());
    const double t = clocks.simTime();
    const std::vector<bool> scanning = site.triggerScans();
    std::vector<bool> answering(n);
    for (std::size_t i = 0; i < n; ++i) answering[i] = site.nav200(i).answering();
    pool.run(n, [&](std::size_t i) {
      const auto scan_wait = std::chrono::milliseconds(scanning[i] ? 1000 : 0);
      const auto fix_wait = std::chrono::milliseconds(answering[i] ? 1000 : 0);
      runtimes[i]->cycle(scan_wait, fix_wait);
    });
    // The truth: contacts begun while the wheels turned, the true pose against the path driven.
    site.withWorld([&](sim::World& world) {
      for (std::size_t i = 0; i < n; ++i) {
        const auto& wv = world.vehicles()[i];
        result.one_way_against_m += against(last_truth[i], {wv.pose.x, wv.pose.y});
        last_truth[i] = {wv.pose.x, wv.pose.y};
        auto& trail = result.vehicles[i].trail;
        if (trail.empty() || std::hypot(trail.back().x - wv.pose.x, trail.back().y - wv.pose.y) > 0.1) {
          trail.push_back({wv.pose.x, wv.pose.y});
        }
        const VehicleAgent& a = runtimes[i]->agent();
        if (a.state() == AgentState::Moving && !a.settling() && std::abs(a.commandedSpeed()) > 0.1 && a.plannedPath().size() >= 2) {
          const auto& path = a.plannedPath();
          OnPath& seen = on_path[i];
          const bool same = seen.size == path.size() && seen.front.x == path.front().x && seen.front.y == path.front().y &&
                            seen.back.x == path.back().x && seen.back.y == path.back().y;
          const planner::PathProjection p = planner::projectOnPath(path, {wv.pose.x, wv.pose.y}, same ? seen.segment : 0, same ? 200 : 0);
          seen = {path.size(), p.segment, path.front(), path.back()};
          const double e = p.distance_m;
          if (e > result.max_tracking_error_m) {
            result.max_tracking_error_m = e;
            result.max_tracking_at = {sc.vehicles[i].name, t, {wv.pose.x, wv.pose.y}};
          }
        }
      }
    });
    for (std::size_t i = 0; i < n; ++i) {
      const sim::ContactCounts c = site.contacts(i);
      const bool driving_now = std::abs(runtimes[i]->agent().commandedSpeed()) > 0.05;
      if (driving_now) {
        result.collisions_static += c.static_objects - contacts_before[i].static_objects;
        result.collisions_vehicle += c.vehicles - contacts_before[i].vehicles;
        result.collisions_moving += c.people - contacts_before[i].people;
      }
      contacts_before[i] = c;
      const auto& s2c = runtimes[i]->agent().scanToCommandUs();
      if (s2c.total() < s2c_seen[i]) s2c_seen[i] = 0;
      for (const double us : s2c.since(s2c_seen[i])) result.scan_to_command_ms.push_back(us / 1000.0);
      s2c_seen[i] = s2c.total();
    }
    if (t + 1e-9 >= next_round) {
      next_round = t + o.fleet_period_s;
      while (result.sent < total && t + 1e-9 >= (scripted ? sc.fleet_missions[result.sent].at_s : next_send)) {
        send();
        next_send += send_every_s;
      }
      while (next_fault < sc.fleet_faults.size() && t + 1e-9 >= sc.fleet_faults[next_fault].at_s) {
        const sim::ScriptedFault& f = sc.fleet_faults[next_fault++];
        for (std::size_t i = 0; i < n; ++i) {
          if (sc.vehicles[i].name != f.vehicle) continue;
          site.inject(i, f.device, f.fault, std::chrono::milliseconds(static_cast<long>(f.seconds * 1000)));
        }
      }
      for (auto* v : fleet_vehicles) site_map->apply(v->takeChanges());
      fleet.tick();
      for (std::size_t i = 0; i < n; ++i) {
        const TrafficView tv = fleet.traffic(sc.vehicles[i].name);
        const bool waiting = tv.state == TrafficState::Waiting;
        if (waiting && !was_waiting[i]) result.vehicles[i].waits.push_back(result.vehicles[i].trail.back());
        was_waiting[i] = waiting;
      }
    }
    if (settle_until < 0 && result.sent == total && ended == total) settle_until = t + 1.0;
    if (o.progress && WallClock::now() - last_progress > std::chrono::seconds(2)) {
      last_progress = WallClock::now();
      std::string status = std::to_string(result.sent) + "/" + std::to_string(total) + " sent, " +
                           std::to_string(result.completed) + " completed, " + std::to_string(result.failed) + " failed";
      for (std::size_t i = 0; i < n; ++i) {
        const auto snap = fleet_vehicles[i]->snapshot();
        const TrafficView tv = fleet.traffic(snap.id);
        char where[64];
        std::snprintf(where, sizeof where, " at (%.1f, %.1f)", snap.pose.x, snap.pose.y);
        status += "; " + snap.id + " " + snap.state + where;
        if (tv.state != TrafficState::Free) status += " " + std::string(toString(tv.state));
        if (tv.waiting_for) status += " for " + *tv.waiting_for;
      }
      o.progress(t, status);
    }
  }
  result.unfinished = result.sent - std::min(result.sent, ended);
  const TrafficCounters tc = fleet.trafficCounters();
  result.waits = tc.waits;
  result.max_wait_s = tc.max_wait_s;
  result.longest_wait_vehicle = tc.longest_wait.vehicle;
  result.longest_wait_for = tc.longest_wait.waiting_for;
  if (!tc.longest_wait.vehicle.empty()) result.longest_wait_from_s = tc.longest_wait.from_s - static_cast<double>(epoch_ms) / 1000.0;
  result.longest_wait_at = tc.longest_wait.at;
  result.yields = tc.yields;
  result.parkings = tc.parkings;
  result.handovers = tc.handovers;
  result.deadlocks_detected = tc.deadlocks_detected;
  result.deadlocks_resolved = tc.deadlocks_resolved;
  const FleetManager::AssignTimes at = fleet.assignTimes();
  result.assign_p50_ms = at.p50_ms;
  result.assign_p99_ms = at.p99_ms;
  result.assign_max_ms = at.max_ms;
  result.assign_cpu_p50_ms = at.cpu_p50_ms;
  result.assign_cpu_p99_ms = at.cpu_p99_ms;
  result.assign_cpu_max_ms = at.cpu_max_ms;
  result.simulated_s = clocks.simTime();
  for (auto& r : runtimes) r->agent().shutdown();
  stopAll();
  result.wall_s = std::chrono::duration<double>(WallClock::now() - wall0).count();
  return result;
}

}  // namespace agv::server
