#include "agv/server/sim_runner.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>
#include <thread>

#include "agv/sim/site.hpp"

namespace agv::server {

namespace {

using WallClock = std::chrono::steady_clock;

bool finished(AgentState s) { return s == AgentState::Arrived || s == AgentState::Failed; }

/// Ground-truth bookkeeping of one vehicle, updated after each of its steps.
struct Watch {
  bool colliding = false;
  std::size_t seen_errors = 0;
  bool done = false;
};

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
  const auto& errors = agent.trackingErrorM();
  while (w.seen_errors < errors.size()) r.tracking.emplace_back(t, errors[w.seen_errors++]);
  if (!w.done && finished(agent.state())) {
    w.done = true;
    r.duration_s = t;
  }
}

void finish(sim::Site& site, std::size_t i, const VehicleAgent& agent, double t, const sim::Scenario& sc,
            VehicleRunResult& r, const Watch& w) {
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
  r.replan_us = agent.replanUs();
  r.scan_to_command_us = agent.scanToCommandUs();
  r.planned = agent.plannedPath();
  r.sensed = agent.mapper().obstacles();
  r.max_tracking_error_m = agent.trackingMaxM();
  r.rms_tracking_error_m = agent.trackingRmsM();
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
  const sim::VehicleSpec& v = sc.vehicles.at(i);
  AgentConfig c;
  c.motor.geometry.wheel_radius_m = v.params.wheel_radius_m;
  c.motor.geometry.gear_ratio = v.params.gear_ratio;
  c.motor.accel_ms = 200;
  c.motor.decel_ms = 200;
  c.map = sc.known;
  c.algorithm = algorithm;
  c.mapper.mount_x_m = v.params.scanner_x_m;
  c.mapper.inflation.inscribed_radius_m = 0.55;  // >= half width + half a cell diagonal
  c.mapper.inflation.inflation_radius_m = 1.2;
  c.follower.max_speed_m_s = v.max_speed_m_s;
  c.follower.wheel_base_m = v.params.wheel_base_m;
  c.localization.wheel_base_m = v.params.wheel_base_m;
  c.vehicle_half_width_m = v.params.width_m / 2;
  c.vehicle_half_length_m = v.params.length_m / 2;
  c.blocked_timeout_s = sc.blocked_timeout_s;
  return c;
}

SimRunResult runScenario(const sim::Scenario& sc, const SimRunOptions& o) {
  sim::SiteOptions so;
  so.lockstep = !o.realtime;
  so.nav200.position_noise_m = sc.noise.nav200_position_m;
  so.nav200.heading_noise_rad = sc.noise.nav200_heading_rad;
  so.nav200.dropout_probability = sc.noise.nav200_dropout;
  so.nav200.seed = o.seed;
  sim::Site site(sim::buildWorld(sc), so);
  const auto endpoints = site.start();

  double sim_time = 0.0;  // the agents' clock in lockstep: the world's time, frozen while connecting
  // The drivers' link clock in lockstep: the wall clock while connecting (the world frozen), then
  // the world's time, so that reconnect backoff and reply timeouts replay alike.
  const auto link_origin = WallClock::now();
  double link_offset_s = 0.0;
  bool connecting = true;
  const devices::LinkClock link_clock = [&] {
    const double s = connecting ? std::chrono::duration<double>(WallClock::now() - link_origin).count() : link_offset_s + sim_time;
    return link_origin + std::chrono::duration_cast<WallClock::duration>(std::chrono::duration<double>(s));
  };
  std::vector<std::unique_ptr<VehicleAgent>> agents;
  for (std::size_t i = 0; i < sc.vehicles.size(); ++i) {
    AgentConfig c = simAgentConfig(sc, i, o.algorithm);
    c.lms151.endpoint = endpoints[i].lms151;
    c.nav200.endpoint = endpoints[i].nav200;
    c.motor.endpoint = endpoints[i].motor;
    if (!o.realtime) {
      c.clock = [&sim_time] { return sim_time; };
      c.threaded_io = false;   // the loop polls its drivers: the world waits for it
      c.lms151.clock = c.nav200.clock = c.motor.clock = link_clock;
      c.fix_every_n_scans = 3;  // 8.3 Hz, each fix waited for
      c.nav200.rate_hz = 1000.0;
    }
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
    link_offset_s = std::chrono::duration<double>(WallClock::now() - link_origin).count();
    connecting = false;
    for (auto& a : agents) a->restart();
    setGoals();
    std::size_t done = 0;
    double settle_until = -1.0;  // after the last loop finished, 1 s for the wheels to come to rest
    while ((settle_until < 0 || sim_time < settle_until) && sim_time < sc.timeout_s) {
      if (settle_until < 0 && done == agents.size()) settle_until = sim_time + 1.0;
      site.advance(o.scan_period_s);
      sim_time = site.time();
      if (o.on_step) o.on_step(sim_time, site);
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
    std::atomic<bool> stop{false};
    std::mutex results_mutex;
    std::vector<std::thread> loops;
    for (std::size_t i = 0; i < agents.size(); ++i) {
      loops.emplace_back([&, i] {
        while (!stop && !finished(agents[i]->state())) {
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
    stop = true;
    for (auto& t : loops) t.join();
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
