// The paper's experiment, live: a vehicle in the simulated site, driven only through its device
// drivers over loopback TCP, plans with D* Lite on a 30 cm grid, meets an obstacle that is not on
// its map, adds it from its scans, re-plans incrementally and reaches the goal without collision.
#include <catch2/catch.hpp>
#include <cmath>
#include <optional>
#include <thread>
#include <vector>

#include "agv/vehicle/agent.hpp"
#include "agv/sim/runner.hpp"
#include "agv/sim/scenario_file.hpp"
#include "agv/sim/site.hpp"

using namespace agv;
using namespace std::chrono_literals;

namespace {

/// Truth at 5 cm with walls; the known map at 30 cm made from the same walls (no hidden box).
std::pair<planner::OccupancyGrid, planner::OccupancyGrid> room(double w_m, double h_m) {
  const int w = static_cast<int>(w_m / 0.05), h = static_cast<int>(h_m / 0.05);
  planner::OccupancyGrid truth(w, h, 0.05);
  for (int x = 0; x < w; ++x) truth.setCost({x, 0}, planner::kLethalCost), truth.setCost({x, h - 1}, planner::kLethalCost);
  for (int y = 0; y < h; ++y) truth.setCost({0, y}, planner::kLethalCost), truth.setCost({w - 1, y}, planner::kLethalCost);
  planner::OccupancyGrid known(static_cast<int>(w_m / 0.3), static_cast<int>(h_m / 0.3), 0.3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (truth.cost({x, y}) == planner::kLethalCost) known.setCost({x / 6, y / 6}, planner::kLethalCost);
    }
  }
  return {truth, known};
}

}  // namespace

TEST_CASE("a hidden obstacle on the planned path is discovered and driven around", "[integration][navigation]") {
  auto [truth, known] = room(12.0, 6.0);
  sim::World world(truth);
  for (double x : {0.1, 4.0, 8.0, 11.9}) {
    world.addReflector({x, 0.1});
    world.addReflector({x, 5.9});
  }
  world.addBox({{5.6, 2.4}, {6.2, 3.6}});  // across the straight line from start to goal
  sim::SimVehicle v;
  v.pose = {1.5, 3.0, 0.0};
  world.addVehicle(v);
  sim::SiteOptions so;
  so.nav200.position_noise_m = 0.003;
  so.nav200.heading_noise_rad = 0.002;
  sim::Site site(std::move(world), so);
  const auto endpoints = site.start();

  server::AgentConfig c;
  c.lms151.endpoint = endpoints[0].lms151;
  c.nav200.endpoint = endpoints[0].nav200;
  c.nav200.rate_hz = 8.0;
  c.motor.endpoint = endpoints[0].motor;
  c.motor.geometry.wheel_radius_m = 0.1;
  c.motor.geometry.gear_ratio = 10.0;
  c.motor.accel_ms = 200;
  c.motor.decel_ms = 200;
  c.map = known;
  c.mapper.max_range_m = 20.0;
  c.mapper.mount_x_m = 0.3;
  c.mapper.inflation.inscribed_radius_m = 0.45;
  c.mapper.inflation.inflation_radius_m = 1.2;
  c.follower.max_speed_m_s = 0.8;
  c.follower.wheel_base_m = 0.5;
  c.localization.wheel_base_m = 0.5;
  server::VehicleAgent agent(c);
  agent.setGoal({10.5, 3.0, 0.0});

  bool collided = false;
  std::size_t max_sensed = 0;
  double max_loc_error = 0.0;
  int steps = 0;
  double slowest_ms = 0;
  const auto deadline = std::chrono::steady_clock::now() + 90s;
  while (std::chrono::steady_clock::now() < deadline && agent.state() != server::AgentState::Arrived &&
         agent.state() != server::AgentState::Failed) {
    const auto s0 = std::chrono::steady_clock::now();
    agent.step(100ms);
    ++steps;
    slowest_ms = std::max(slowest_ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - s0).count());
    const sim::SimPose t = site.withWorld([](sim::World& w) { return w.vehicles()[0].pose; });
    if (agent.localizationStatus().initialised) {
      max_loc_error = std::max(max_loc_error, std::hypot(t.x - agent.pose().x, t.y - agent.pose().y));
    }
    collided = collided || site.withWorld([](sim::World& w) { return w.collides(0); });
    max_sensed = std::max(max_sensed, agent.mapper().lastChangedCells());
  }
  const sim::SimPose end = site.withWorld([](sim::World& w) { return w.vehicles()[0].pose; });
  agent.shutdown();
  site.stop();
  const auto loc = agent.localizationStatus();
  INFO("state " << server::toString(agent.state()) << " " << agent.failureReason() << " at " << end.x << ", " << end.y
                << " estimated " << agent.pose().x << ", " << agent.pose().y << " fixes " << loc.fixes_accepted
                << " rejected " << loc.fixes_rejected << " max localization error " << max_loc_error << " steps " << steps << " slowest "
                << slowest_ms << " ms scans " << agent.scanToCommandUs().total());
  std::string seen;
  for (double y = 3.75; y > 2.2; y -= 0.3) {
    for (double x = 5.25; x < 6.5; x += 0.3) {
      const auto cell = *agent.mapper().obstacles().worldToCell({x, y});
      seen += agent.mapper().obstacles().cost(cell) == planner::kLethalCost ? '#' : '.';
    }
    seen += '/';
  }
  INFO("sensed around the box (x 5.25..6.45, y 3.75..2.25): " << seen);
  REQUIRE(agent.state() == server::AgentState::Arrived);
  CHECK_FALSE(collided);
  CHECK(std::hypot(end.x - 10.5, end.y - 3.0) < 0.15);
  CHECK(agent.replans() >= 1);           // the hidden box forced re-planning ...
  CHECK(agent.plansFromScratch() == 1);  // ... incrementally, never from scratch
  CHECK(max_sensed > 0);
  CHECK(max_loc_error < 0.08);  // EKF of NAV200 fixes and odometry, against the ground truth
  CHECK(agent.emergencyStops() == 0);
  CHECK_FALSE(agent.scanToCommandUs().empty());
  // The box is now on the vehicle's map.
  CHECK(agent.mapper().obstacles().cost(*agent.mapper().obstacles().worldToCell({5.65, 3.0})) == planner::kLethalCost);
}

TEST_CASE("a new goal at full speed: the vehicle stops and drives the new path from where it stands",
          "[integration][navigation]") {
  // A dispatcher redirects a vehicle under way (a mission handed over, a yield): at 1 m/s along
  // aisle B of the shipped warehouse it is sent back west, or into the cross aisle just ahead.
  // Planned at once from where it was told and driven at once, the new path began some 10 cm
  // behind the vehicle, which was still rolling to a stop: up to 9.5 cm of tracking error against
  // the truth (8 cm in fleet runs of warehouse10, seed 3). Driven once the wheels stand, from
  // where they stand, the path begins under it.
  sim::Scenario sc = server::loadScenario(AGV_SOURCE_DIR "/docker/scenarios/warehouse.json", 1);
  sim::VehicleSpec v = sc.vehicles.at(1);
  v.start = {2.0, 8.4, 0.0};              // B-west
  v.goal = sim::SimPose{16.5, 8.4, 0.0};  // B-east
  sc.vehicles = {v};
  sc.boxes.clear();
  sc.moving.clear();
  sc.timeout_s = 60.0;
  // Halted first (a cancel, a yield) and given the new goal while its wheels still roll out: the
  // same, though its follower stands by then.
  const planner::Pose2 back_west{4.0, 8.4, 3.1416}, cross_west{7.2, 6.6, 1.5708};
  using Changes = std::vector<server::SimRunOptions::GoalChange>;
  for (const Changes& changes : {Changes{{5.0, 0, back_west}}, Changes{{5.0, 0, cross_west}},
                                 Changes{{5.0, 0, std::nullopt}, {5.04, 0, back_west}}}) {
    server::SimRunOptions o;
    o.seed = 1;
    o.goal_changes = changes;
    const auto r = server::runScenario(sc, o).vehicles.at(0);
    const planner::Pose2 goal = *changes.back().goal;
    double at_change = 0.0;
    for (const auto& s : r.truth) {
      if (s.t_s <= changes.back().at_s) at_change = s.speed_m_s;
    }
    INFO("new goal (" << goal.x << ", " << goal.y << ")" << (changes.size() > 1 ? " after a halt" : "") << ": "
                      << (r.reached_goal ? "arrived" : r.failure_reason) << " after " << r.duration_s << " s, max cross-track "
                      << r.truth_figures.max_cross_track_m << " m, speed at the change " << at_change);
    REQUIRE(at_change > 0.8);  // it was under way (rolling out, after the halt)
    CHECK(r.reached_goal);
    CHECK(r.collisions == 0);
    CHECK(r.truth_figures.goal_error_m < 0.1);
    CHECK(r.truth_figures.max_cross_track_m <= 0.05);
  }
}
