#include "agv/sim/runner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>
#include <thread>

#include "agv/planner/inflation.hpp"
#include "agv/devices/io/worker.hpp"
#include "agv/planner/planner.hpp"
#include "agv/planner/running_stats.hpp"
#include "agv/sim/site.hpp"
#include "agv/vehicle/vehicle_config.hpp"

namespace agv::server {

namespace {

using WallClock = std::chrono::steady_clock;

bool finished(AgentState s) { return s == AgentState::Arrived || s == AgentState::Failed; }

/// Ground-truth bookkeeping of one vehicle, updated after each of its steps.
struct Watch {
  bool colliding = false;
  /// How many of the agent's samples (tracking error, re-plan and scan-to-command times) the
  /// run has taken: the agent keeps a bounded window, the run every sample of its own.
  std::uint64_t seen_errors = 0, seen_replans = 0, seen_s2c = 0;
  bool done = false;
  double cross_track_sq = 0.0, localization_sq = 0.0;
  /// The path the vehicle would drive on its known map alone: a hidden obstacle sensed on it is
  /// one the vehicle met (whether it saw it before its first plan or on the way).
  std::vector<planner::Point2> known_path;
  std::uint64_t replans_at_meeting = 0;
  const planner::OccupancyGrid* known = nullptr;  ///< the map the vehicle was given
  const std::vector<sim::HiddenBox>* boxes = nullptr;  ///< the world's hidden boxes (truth)
};

/// Distance from `p` to the polyline `path` (to its one point if it has one).
double distanceToPath(const std::vector<planner::Point2>& path, planner::Point2 p) {
  if (path.size() == 1) return std::hypot(p.x - path[0].x, p.y - path[0].y);
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t k = 1; k < path.size(); ++k) {
    const planner::Point2 a = path[k - 1], b = path[k];
    const double dx = b.x - a.x, dy = b.y - a.y, len2 = dx * dx + dy * dy;
    const double u = len2 > 0 ? std::clamp(((p.x - a.x) * dx + (p.y - a.y) * dy) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, std::hypot(p.x - (a.x + u * dx), p.y - (a.y + u * dy)));
  }
  return best;
}

/// Whether the sensed map has an obstacle on a cell of `path` that the known map lacks and that
/// is one of the world's hidden boxes (within a cell of it: not a person passing by).
bool hiddenObstacleOn(const std::vector<planner::Point2>& path, const planner::OccupancyGrid& known,
                      const planner::OccupancyGrid& sensed, const std::vector<sim::HiddenBox>& boxes) {
  const double margin = sensed.resolution();
  const auto inBox = [&](planner::Point2 q) {
    return std::any_of(boxes.begin(), boxes.end(), [&](const sim::HiddenBox& b) {
      return q.x >= b.min.x - margin && q.x <= b.max.x + margin && q.y >= b.min.y - margin && q.y <= b.max.y + margin;
    });
  };
  for (std::size_t k = 1; k < path.size(); ++k) {
    const planner::Point2 a = path[k - 1], b = path[k];
    const int n = std::max(1, static_cast<int>(std::ceil(std::hypot(b.x - a.x, b.y - a.y) / (sensed.resolution() / 2))));
    for (int j = 0; j <= n; ++j) {
      const planner::Point2 q{a.x + (b.x - a.x) * j / n, a.y + (b.y - a.y) * j / n};
      const auto c = sensed.worldToCell(q);
      if (!c || !known.inBounds(*c)) continue;
      if (sensed.cost(*c) == planner::kLethalCost && known.cost(*c) != planner::kLethalCost &&
          inBox(sensed.cellCenter(*c))) {
        return true;
      }
    }
  }
  return false;
}

/// The samples of `stats` the run has not taken yet (`seen` of them taken; fewer held after a
/// restart of the agent: from its first again), appended to `out` by `take`.
template <typename Take>
void takeNew(const planner::RunningStats& stats, std::uint64_t& seen, Take take) {
  if (stats.total() < seen) seen = 0;
  for (double x : stats.since(seen)) take(x);
  seen = stats.total();
}

void takeLatencies(const VehicleAgent& agent, VehicleRunResult& r, Watch& w) {
  takeNew(agent.replanUs(), w.seen_replans, [&](double us) { r.replan_us.push_back(us); });
  takeNew(agent.scanToCommandUs(), w.seen_s2c, [&](double us) { r.scan_to_command_us.push_back(us); });
}

void observe(sim::Site& site, std::size_t i, const VehicleAgent& agent, double t, VehicleRunResult& r, Watch& w) {
  // A contact while the wheels turn is a collision, unless a moving obstacle (which does not
  // avoid the vehicle) came in from the side or from behind; contacts of a standing vehicle and
  // those side hits are counted apart.
  const auto [pose, hit, moving, struck] = site.withWorld([i](sim::World& world) {
    const sim::SimVehicle& me = world.vehicles()[i];
    const auto contact = world.contact(i);
    bool from_side = false;
    if (contact == sim::World::Contact::Moving) {
      const double c = std::cos(me.pose.theta), s = std::sin(me.pose.theta);
      from_side = true;
      for (const auto& m : world.movingObstacles()) {
        const double dx = m.position.x - me.pose.x, dy = m.position.y - me.pose.y;
        if (std::hypot(dx, dy) > me.params.length_m + m.radius_m) continue;
        if (c * dx + s * dy > me.params.length_m / 4) from_side = false;  // in front: driven into
      }
    }
    return std::tuple{me.pose, contact, std::abs(me.left_rpm) + std::abs(me.right_rpm) > 1.0, from_side};
  });
  TruthSample sample;
  sample.t_s = t;
  sample.pose = {pose.x, pose.y, pose.theta};
  sample.speed_m_s = site.withWorld([i](sim::World& world) { return world.vehicles()[i].forwardSpeed(); });
  sample.commanded_m_s = agent.commandedSpeed();
  for (const auto& a : agent.alarms()) sample.alarms.push_back(a.code);
  sample.state = std::string(toString(agent.state()));
  r.truth.push_back(std::move(sample));
  const bool touching = hit != sim::World::Contact::None;
  if (touching && !w.colliding) {
    const char* with = hit == sim::World::Contact::Static ? "static" : hit == sim::World::Contact::Moving ? "moving" : "vehicle";
    r.contacts.push_back({t, {pose.x, pose.y, pose.theta}, with, moving && !struck});
    if (moving && !struck) {
      ++r.collisions;
      if (hit == sim::World::Contact::Moving) ++r.moving_obstacle_collisions;
    } else {
      ++r.struck_while_stopped;
    }
  }
  w.colliding = touching;
  if (r.trail.empty() || std::hypot(r.trail.back().x - pose.x, r.trail.back().y - pose.y) > 0.05) {
    r.trail.push_back({pose.x, pose.y});
  }
  takeNew(agent.trackingErrorM(), w.seen_errors, [&](double e) { r.tracking.emplace_back(t, e); });
  takeLatencies(agent, r, w);

  // The truth's figures: the vehicle that drives against the path it drives and its estimate.
  TruthFigures& f = r.truth_figures;
  if (agent.localizationStatus().initialised) {
    const planner::Pose2 est = agent.pose();
    const double e = std::hypot(est.x - pose.x, est.y - pose.y);
    f.max_localization_error_m = std::max(f.max_localization_error_m, e);
    w.localization_sq += e * e;
    ++f.localization_samples;
    f.rms_localization_error_m = std::sqrt(w.localization_sq / static_cast<double>(f.localization_samples));
  }
  const auto& path = agent.plannedPath();
  if (agent.state() == AgentState::Moving && !agent.settling() && !path.empty()) {
    const double d = distanceToPath(path, {pose.x, pose.y});
    f.max_cross_track_m = std::max(f.max_cross_track_m, d);
    w.cross_track_sq += d * d;
    ++f.cross_track_samples;
    f.rms_cross_track_m = std::sqrt(w.cross_track_sq / static_cast<double>(f.cross_track_samples));
  }
  if (!r.met_hidden_obstacle && !w.known_path.empty() && w.known && w.boxes &&
      hiddenObstacleOn(w.known_path, *w.known, agent.mapper().obstacles(), *w.boxes)) {
    r.met_hidden_obstacle = true;
    w.replans_at_meeting = agent.replans();
  }
  if (!w.done && finished(agent.state())) {
    w.done = true;
    r.duration_s = t;
    if (agent.state() == AgentState::Arrived && agent.goal()) {
      const planner::Pose2 g = *agent.goal();
      f.goal_error_m = std::hypot(g.x - pose.x, g.y - pose.y);
      f.goal_heading_error_rad = std::abs(std::remainder(g.theta - pose.theta, 2 * std::numbers::pi));
    }
  }
}

void finish(sim::Site& site, std::size_t i, const VehicleAgent& agent, double t, const sim::Scenario& sc,
            VehicleRunResult& r, Watch& w) {
  r.reached_goal = agent.state() == AgentState::Arrived;
  r.failure_reason = agent.failureReason();
  if (!r.reached_goal && r.failure_reason.empty()) {
    r.failure_reason = "timeout: not at the goal after " + std::to_string(static_cast<int>(sc.timeout_s)) + " s";
  }
  if (!w.done) r.duration_s = t;
  site.withWorld([&](sim::World& world) {
    r.path_length_m = world.vehicles()[i].distance_m;
    r.stopped_at_end = std::abs(world.vehicles()[i].left_rpm) + std::abs(world.vehicles()[i].right_rpm) < 1.0;
  });
  r.replans = agent.replans();
  r.plans_from_scratch = agent.plansFromScratch();
  r.emergency_stops = agent.emergencyStops();
  takeLatencies(agent, r, w);
  r.planned = agent.plannedPath();
  r.sensed = agent.mapper().obstacles();
  r.estimated_max_tracking_error_m = agent.trackingMaxM();
  r.estimated_rms_tracking_error_m = agent.trackingRmsM();
  r.max_tracking_error_m = r.truth_figures.max_cross_track_m;
  r.rms_tracking_error_m = r.truth_figures.rms_cross_track_m;
  if (r.met_hidden_obstacle) r.replans_after_meeting = agent.replans() - w.replans_at_meeting;
}

std::string status(const std::vector<std::unique_ptr<VehicleAgent>>& agents) {
  std::string s;
  for (const auto& a : agents) {
    if (!s.empty()) s += ", ";
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s at (%.2f, %.2f), %llu re-plans", std::string(toString(a->state())).c_str(),
                  a->pose().x, a->pose().y, static_cast<unsigned long long>(a->replans()));
    s += buf;
  }
  return s;
}

}  // namespace

AgentConfig simAgentConfig(const sim::Scenario& sc, std::size_t i, planner::Algorithm algorithm) {
  return agentConfigFor(sim::vehicleBody(sc.vehicles.at(i)), sc.known, algorithm, sc.blocked_timeout_s);
}

LockstepClocks::LockstepClocks() : origin_(WallClock::now()) {}

void LockstepClocks::connected() {
  link_offset_s_ = std::chrono::duration<double>(WallClock::now() - origin_).count();
  connecting_ = false;
}

std::function<double()> LockstepClocks::loopClock() {
  return [this] { return sim_time_; };
}

devices::LinkClock LockstepClocks::linkClock() {
  return [this] {
    const double s = connecting_ ? std::chrono::duration<double>(WallClock::now() - origin_).count() : link_offset_s_ + sim_time_;
    return origin_ + std::chrono::duration_cast<WallClock::duration>(std::chrono::duration<double>(s));
  };
}

void makeLockstep(AgentConfig& c, LockstepClocks& clocks) {
  c.clock = clocks.loopClock();
  c.threaded_io = false;  // the loop polls its drivers: the world waits for it
  c.lms151.clock = c.nav200.clock = c.motor.clock = clocks.linkClock();
  c.fix_every_n_scans = 3;  // 8.3 Hz, each fix waited for
  c.nav200.rate_hz = 1000.0;
}

SimRunResult runScenario(const sim::Scenario& sc, const SimRunOptions& o) {
  sim::Site site(sim::buildWorld(sc), sim::siteOptions(sc, o.seed, !o.realtime));
  const auto endpoints = site.start();

  LockstepClocks clocks;
  double sim_time = 0.0;  // the run's time: the world's in lockstep (clocks.simTime()), the wall's in real time
  std::vector<std::unique_ptr<VehicleAgent>> agents;
  for (std::size_t i = 0; i < sc.vehicles.size(); ++i) {
    AgentConfig c = simAgentConfig(sc, i, o.algorithm);
    c.lms151.endpoint = endpoints[i].lms151;
    c.nav200.endpoint = endpoints[i].nav200;
    c.motor.endpoint = endpoints[i].motor;
    if (!o.realtime) makeLockstep(c, clocks);
    if (o.log) {
      c.log = [&o, &sim_time, i, realtime = o.realtime, wall0 = WallClock::now()](const std::string& line) {
        o.log(i, realtime ? std::chrono::duration<double>(WallClock::now() - wall0).count() : sim_time, line);
      };
    }
    agents.push_back(std::make_unique<VehicleAgent>(std::move(c)));
  }
  SimRunResult result;
  result.realtime = o.realtime;
  result.vehicles.resize(agents.size());
  std::vector<Watch> watch(agents.size());
  for (std::size_t i = 0; i < watch.size(); ++i) {
    Watch& w = watch[i];
    w.known = &sc.known;
    w.boxes = &sc.boxes;
    const sim::VehicleSpec& v = sc.vehicles[i];
    if (!v.goal || sc.boxes.empty()) continue;
    const AgentConfig c = simAgentConfig(sc, i, planner::Algorithm::AStar);
    const planner::OccupancyGrid costs = planner::Inflator(c.mapper.inflation, sc.known.resolution()).inflate(sc.known);
    const auto from = costs.worldToCell({v.start.x, v.start.y}), to = costs.worldToCell({v.goal->x, v.goal->y});
    if (!from || !to) continue;
    auto p = planner::makePlanner(planner::Algorithm::AStar, costs);
    p->setGoal(*to);
    p->setStart(*from);
    if (const auto r = p->plan(); r.found()) w.known_path = r.world_path;
  }
  for (std::size_t i = 0; i < agents.size(); ++i) result.vehicles[i].name = sc.vehicles[i].name;
  const auto wall0 = WallClock::now();
  auto last_progress = wall0;
  const auto report = [&](double t) {
    if (o.progress && WallClock::now() - last_progress > std::chrono::seconds(2)) {
      last_progress = WallClock::now();
      o.progress(t, status(agents));
    }
  };
  const auto setGoals = [&] {
    for (std::size_t i = 0; i < agents.size(); ++i) {
      if (sc.vehicles[i].goal) agents[i]->setGoal({sc.vehicles[i].goal->x, sc.vehicles[i].goal->y, sc.vehicles[i].goal->theta});
    }
  };

  if (!o.realtime) {
    // Connect with the world frozen: every link up, localised, and each scanner's last scan taken.
    const auto connect_deadline = wall0 + std::chrono::seconds(30);
    while (true) {
      site.triggerScans();
      bool ready = true;
      for (std::size_t i = 0; i < agents.size(); ++i) {
        agents[i]->step(std::chrono::milliseconds(200), std::chrono::milliseconds(500));
        ready = ready && agents[i]->linksUp() && agents[i]->localizationStatus().initialised &&
                agents[i]->scansReceived() == site.lms151(i).scansSent() && !site.lms151(i).scanPending();
      }
      if (ready) break;
      if (WallClock::now() > connect_deadline) {
        for (std::size_t i = 0; i < agents.size(); ++i) {
          const VehicleAgent& a = *agents[i];
          std::string why = "lms151 " + std::string(devices::toString(a.lms151Link())) + ", nav200 " +
                            std::string(devices::toString(a.nav200Link())) + ", motor " +
                            std::string(devices::toString(a.motorLink())) +
                            (a.localizationStatus().initialised ? "" : ", no NAV200 fix (too few reflectors in view?)");
          result.vehicles[i].failure_reason = "the devices did not come up within 30 s: " + why;
        }
        site.stop();
        return result;
      }
    }
    site.reseed(o.seed);
    clocks.connected();
    for (auto& a : agents) a->restart();
    setGoals();
    std::size_t done = 0;
    double settle_until = -1.0;  // after the last loop finished, 1 s for the wheels to come to rest
    while ((settle_until < 0 || sim_time < settle_until) && sim_time < sc.timeout_s) {
      if (settle_until < 0 && done == agents.size()) settle_until = sim_time + 1.0;
      site.advance(o.scan_period_s);
      sim_time = site.time();
      clocks.setSimTime(sim_time);
      if (o.on_step) o.on_step(sim_time, site);
      for (const auto& g : o.goal_changes) {
        if (g.vehicle >= agents.size() || g.at_s > sim_time || g.at_s <= sim_time - o.scan_period_s) continue;
        if (g.goal) {
          agents[g.vehicle]->setGoal(*g.goal);
        } else {
          agents[g.vehicle]->clearGoal();
        }
      }
      const std::vector<bool> scanning = site.triggerScans();
      done = 0;
      for (std::size_t i = 0; i < agents.size(); ++i) {
        // A finished loop still takes its scan. The loop waits only for what the devices send:
        // a scan that went out, a fix that a unit answering will send (a silent device costs no
        // wall time, and the run replays alike).
        const auto scan_wait = std::chrono::milliseconds(scanning[i] ? 1000 : 0);
        const auto fix_wait = std::chrono::milliseconds(site.nav200(i).answering() ? 1000 : 0);
        agents[i]->step(scan_wait, fix_wait);
        observe(site, i, *agents[i], sim_time, result.vehicles[i], watch[i]);
        done += watch[i].done ? 1 : 0;
      }
      report(sim_time);
    }
  } else {
    setGoals();
    std::mutex results_mutex;
    std::vector<devices::io::Worker> loops;  // one per vehicle, until it finishes or the run ends
    for (std::size_t i = 0; i < agents.size(); ++i) {
      loops.emplace_back("sim vehicle " + std::to_string(i), [&, i](std::stop_token stop) {
        while (!stop.stop_requested() && !finished(agents[i]->state())) {
          agents[i]->step(std::chrono::milliseconds(100));
          const double t = std::chrono::duration<double>(WallClock::now() - wall0).count();
          if (i == 0 && o.on_step) o.on_step(t, site);
          std::lock_guard lock(results_mutex);
          observe(site, i, *agents[i], t, result.vehicles[i], watch[i]);
        }
      });
    }
    while (true) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      sim_time = std::chrono::duration<double>(WallClock::now() - wall0).count();
      bool all = true;
      {
        std::lock_guard lock(results_mutex);
        for (const auto& w : watch) all = all && w.done;
        report(sim_time);
      }
      if (all || sim_time > sc.timeout_s) break;
    }
    for (auto& loop : loops) loop.requestStop();
    loops.clear();  // joins them
  }
  for (std::size_t i = 0; i < agents.size(); ++i) {
    finish(site, i, *agents[i], sim_time, sc, result.vehicles[i], watch[i]);
    agents[i]->shutdown();
  }
  site.stop();
  result.sim_time_s = sim_time;
  result.wall_time_s = std::chrono::duration<double>(WallClock::now() - wall0).count();
  return result;
}

}  // namespace agv::server
