// Issue 4's targets on the lockstep clock: over 50 seeded random scenarios in which a path exists
// the goal is reached in every one with zero collisions; where no path exists the vehicle stops,
// says why, and does not collide. Every run goes through the drivers to the emulators over
// loopback, exactly as agv-sim runs it.
#include <catch2/catch.hpp>

#include <string>

#include "agv/server/fleet.hpp"
#include "agv/sim/scenario_file.hpp"
#include "agv/sim/runner.hpp"
#include "agv/sim/scenario.hpp"
#include "agv/sim/sim_control.hpp"

using namespace agv;

namespace {

/// The loop's log lines of the last run (fault reactions, link changes), for the failure message.
std::string g_log;

server::SimRunResult runSeed(const sim::Scenario& sc, std::uint32_t seed) {
  server::SimRunOptions o;
  o.seed = seed;
  g_log.clear();
  o.log = [](std::size_t, double t, const std::string& line) {
    if (g_log.size() < 4000) g_log += std::to_string(t).substr(0, 6) + " s: " + line + "\n";
  };
  return server::runScenario(sc, o);
}

}  // namespace

TEST_CASE("50 seeded random scenarios with a path: every goal reached round a hidden obstacle, no collision, on track in truth") {
  int runs = 0, skipped = 0;
  std::size_t moving_collisions = 0, struck = 0;
  double worst_max_error = 0.0, worst_rms_error = 0.0, worst_localization = 0.0, worst_goal = 0.0;
  std::uint32_t worst_seed = 0;
  sim::RandomScenarioOptions options;
  options.max_speed_m_s = 1.0;  // the issue's tracking target is at 1 m/s
  for (std::uint32_t seed = 1; runs < 50; ++seed) {
    const sim::Scenario sc = sim::randomScenario(seed, options);
    REQUIRE(sc.expect_reachable.has_value());
    if (!*sc.expect_reachable) {  // the generator could not keep a way around its boxes
      ++skipped;
      REQUIRE(skipped < 10);
      continue;
    }
    const auto r = runSeed(sc, seed);
    REQUIRE(r.vehicles.size() == 1);
    const auto& v = r.vehicles[0];
    INFO("seed " << seed << ": " << v.failure_reason << "\n" << g_log);
    CHECK(v.reached_goal);
    // Never into a wall, a machine, a hidden box or another vehicle.
    CHECK(v.collisions - v.moving_obstacle_collisions == 0);
    moving_collisions += v.moving_obstacle_collisions;
    if (v.moving_obstacle_collisions > 0) WARN("seed " << seed << ": touched a person who walked into its way");
    // Contacts of a standing vehicle, or from the side or behind: only a person walking into it.
    for (const auto& c : v.contacts) {
      INFO("contact at t = " << c.t_s << " s with " << c.with << (c.counted ? " (driving into it)" : ""));
      CHECK((c.counted || c.with == "moving"));
    }
    struck += v.struck_while_stopped;
    CHECK(v.stopped_at_end);
    CHECK(v.plans_from_scratch == 1);
    // What the run exists for: a hidden box on the way the known map gives, sensed, and the
    // vehicle re-planning (incrementally) round it; else "no collision" would prove nothing.
    CHECK(v.met_hidden_obstacle);
    CHECK(v.replans_after_meeting >= 1);
    // The executed path within +-5 cm of the planned one, RMS at most 2 cm, with the default
    // noise: from the world's truth (the true pose against the path being driven), not from the
    // loop's own estimate.
    const auto& f = v.truth_figures;
    REQUIRE(f.cross_track_samples > 100);
    CHECK(v.max_tracking_error_m == f.max_cross_track_m);
    CHECK(f.max_cross_track_m <= 0.05);
    CHECK(f.rms_cross_track_m <= 0.02);
    // Arrived where it was sent, in truth: within the follower's tolerance plus the localization error.
    CHECK(f.goal_error_m <= 0.05);
    if (f.max_cross_track_m > worst_max_error) worst_seed = seed;
    worst_max_error = std::max(worst_max_error, f.max_cross_track_m);
    worst_rms_error = std::max(worst_rms_error, f.rms_cross_track_m);
    worst_localization = std::max(worst_localization, f.max_localization_error_m);
    worst_goal = std::max(worst_goal, f.goal_error_m);
    ++runs;
  }
  // People here walk their loops without regard for vehicles; the loop slows for what is in the
  // corridor ahead and waits before turning on the spot with anything in its sweep circle, and
  // touches none of them (a person walking into a vehicle from the side or behind, or into one
  // that stands, is counted apart, as struck while stopped).
  CHECK(moving_collisions == 0);
  WARN("worst true cross-track error over 50 runs: max " << worst_max_error << " m (seed " << worst_seed << "), RMS "
                                                         << worst_rms_error << " m; localization error max " << worst_localization
                                                         << " m; goal error max " << worst_goal << " m; moving-obstacle contacts: "
                                                         << moving_collisions << ", struck while stopped: " << struck);
}

TEST_CASE("random scenarios without a path: a clear reason, stopped, no collision") {
  sim::RandomScenarioOptions o;
  o.unreachable = true;
  for (std::uint32_t seed = 101; seed <= 105; ++seed) {
    const sim::Scenario sc = sim::randomScenario(seed, o);
    REQUIRE(sc.expect_reachable == false);
    const auto r = runSeed(sc, seed);
    const auto& v = r.vehicles[0];
    INFO("seed " << seed << ": " << v.failure_reason << "\n" << g_log);
    CHECK_FALSE(v.reached_goal);
    CHECK(v.failure_reason.find("goal unreachable") != std::string::npos);
    CHECK(v.collisions == 0);
    CHECK(v.stopped_at_end);
    CHECK(v.duration_s < sc.timeout_s);  // gave up on its own, not stopped by the run's timeout
  }
}

TEST_CASE("the lockstep clock: the same seed gives the same run, another seed another") {
  const sim::Scenario sc = sim::randomScenario(3);
  const auto a = runSeed(sc, 3), b = runSeed(sc, 3), c = runSeed(sc, 4);
  REQUIRE(a.vehicles[0].reached_goal);
  CHECK(a.vehicles[0].trail == b.vehicles[0].trail);
  CHECK(a.vehicles[0].replans == b.vehicles[0].replans);
  CHECK(a.vehicles[0].path_length_m == b.vehicles[0].path_length_m);
  CHECK(a.vehicles[0].tracking == b.vehicles[0].tracking);
  CHECK(a.sim_time_s == b.sim_time_s);
  // Another seed of the noise (same floor): the run differs in its details.
  CHECK(a.vehicles[0].trail != c.vehicles[0].trail);
  // Faster than real time (a figure, not a timing assertion: the loop waits for nothing).
  WARN("simulated " << a.sim_time_s << " s in " << a.wall_time_s << " s of wall time");
}

TEST_CASE("random scenarios are drawn from their seed") {
  const auto a = sim::randomScenario(11), b = sim::randomScenario(11), c = sim::randomScenario(12);
  CHECK(a.known == b.known);
  CHECK(a.vehicles[0].start.x == b.vehicles[0].start.x);
  CHECK(a.boxes.size() == b.boxes.size());
  CHECK_FALSE(a.known == c.known);
  for (const auto& s : {a, c}) {
    const auto& v = s.vehicles[0];
    CHECK(std::hypot(v.goal->x - v.start.x, v.goal->y - v.start.y) >= 5.0);
  }
}

TEST_CASE("scenario files: read, and bad ones refused with the key") {
  using agv::server::parseScenario;
  using agv::sim::ScenarioError;
  const std::string ok = R"({"generate": {"width": 30, "height": 20},
    "vehicles": [{"name": "a", "start": [1, 1, 0], "goal": [5, 1, 0]}, {"start": [2, 2, 0]}],
    "stations": [{"name": "dock", "pose": [3, 3, 1.5]}], "hiddenBoxes": [{"min": [4, 4], "max": [5, 5]}]})";
  const auto s = parseScenario(ok, "site.json", ".");
  REQUIRE(s.vehicles.size() == 2);
  CHECK(s.vehicles[1].name == "agv-2");
  CHECK_FALSE(s.vehicles[1].goal.has_value());
  CHECK(s.stations.at(0).name == "dock");
  CHECK(s.boxes.size() == 1);
  CHECK_FALSE(s.reflectors.empty());  // default: along the walls
  const auto world = agv::sim::buildWorld(s);
  CHECK(world.vehicles().size() == 2);
  const auto refuses = [](const std::string& text, const std::string& what) {
    try {
      parseScenario(text, "site.json", ".");
    } catch (const ScenarioError& e) {
      INFO(e.what());
      CHECK(std::string(e.what()).find(what) != std::string::npos);
      return;
    }
    FAIL("accepted: " << text);
  };
  refuses("{", "not valid JSON");
  refuses(R"({"generate": {"width": 30, "height": 20}})", "missing key 'vehicle'");
  refuses(R"({"generate": {"width": 30, "height": 20}, "vehicle": {"start": [1, 1]}})", "vehicle.start: expected an array of 3");
  refuses(R"({"generate": {"width": 30, "height": 20}, "vehicle": {"start": [100, 1, 0]}})", "outside the map");
  refuses(R"({"generate": {"width": 30, "height": 20}, "vehicles": [{"name": "x", "start": [1, 1, 0]}, {"name": "x", "start": [2, 2, 0]}]})", "two vehicles are named 'x'");
  refuses(R"({"generate": {"width": 30, "height": 20}, "vehicle": {"start": [1, 1, 0]}, "hiddenBoxes": [{"min": [2, 2], "max": [1, 3]}]})", "max must be greater");
  refuses(R"({"map": "missing.map", "vehicle": {"start": [1, 1, 0]}})", "missing.map");
  const std::string v = R"("generate": {"width": 30, "height": 20}, "vehicle": {"start": [1, 1, 0]})";
  refuses("{" + v + R"(, "zones": [{"type": "narrow", "min": [1, 1], "max": [2, 2]}]})",
          "zones[0].type: 'narrow' is not a zone type (singleVehicle, oneWay, sameDirection)");
  refuses("{" + v + R"(, "zones": [{"type": "oneWay", "min": [1, 1], "max": [2, 2]}]})", "zones[0].direction: missing");
  refuses("{" + v + R"(, "zones": [{"type": "oneWay", "direction": "north", "min": [1, 1], "max": [2, 2]}]})",
          "zones[0].direction: 'north' is not a direction");
  const auto one_way = parseScenario("{" + v + R"(, "zones": [{"name": "a", "type": "oneWay", "direction": "-y", "min": [1, 1], "max": [2, 5]}]})",
                                     "site.json", ".");
  REQUIRE(one_way.zones.size() == 1);
  CHECK(one_way.zones[0].type == agv::server::SiteZone::Type::OneWay);
  CHECK(one_way.zones[0].direction.y == -1.0);
  const auto lane = parseScenario("{" + v + R"(, "zones": [{"name": "aisle 1", "type": "sameDirection", "min": [1, 1], "max": [9, 2.5]}]})",
                                  "site.json", ".");
  REQUIRE(lane.zones.size() == 1);
  CHECK(lane.zones[0].type == agv::server::SiteZone::Type::SameDirection);
  CHECK(lane.zones[0].name == "aisle 1");
  const auto config = agv::server::trafficConfigFor(agv::sim::siteDescription(lane, "lane"));
  REQUIRE(config.options.same_direction_zones.size() == 1);
  CHECK(config.options.same_direction_zones[0].x1 == 9.0);
  CHECK(config.options.single_vehicle_zones.empty());
}
