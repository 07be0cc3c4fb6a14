// The loop's fault policy (docs/devices.md), driven as a plant engineer would: a device fault
// while the vehicle drives at 1 m/s towards a box dropped 1.2 m ahead of its bumper, which it has
// not seen yet. Everything is measured in the simulated world's truth: the footprint never
// touches the box, the distance driven after a laser or motor fault stays within the braking
// distance plus two scan periods of travel, the mission resumes and completes, and the alarms
// come and go in the documented order. Lockstep, so a run replays alike.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <string>

#include "agv/sim/fault_trial.hpp"
#include "agv/sim/scenario_file.hpp"
#include "agv/sim/scenario.hpp"

using namespace agv;
using devices::emulators::Fault;

namespace {

constexpr double kScanPeriod = 0.04;

server::FaultTrial trial(const server::FaultSpec& f) {
  server::FaultTrialOptions o;
  o.fault = f;
  return server::runFaultTrial(o);
}

bool saw(const server::FaultTrial& r, const char* alarm) {
  return std::find(r.alarm_order.begin(), r.alarm_order.end(), alarm) != r.alarm_order.end();
}

}  // namespace

TEST_CASE("laser and motor faults: stop within two scan periods, never into the unseen box, then on to the goal",
          "[integration][faults]") {
  for (const auto& f : server::standardFaults()) {
    const bool link = f.fault == Fault::Stall || f.fault == Fault::CloseConnection;
    if (f.device == sim::Device::Nav200 || !link) continue;
    const auto r = trial(f);
    INFO(f.name << ": " << r.describe());
    REQUIRE(r.fault_at_s > 0);
    const bool laser = f.device == sim::Device::Lms151;
    // Laser: the loop commands zero two scan periods after the last scan (the fault begins just
    // after one). Motor: the loop cannot reach the board, whose own watchdog (100 ms) stops it.
    const double reaction_s = laser ? 2.0 * kScanPeriod : 0.1;
    CHECK(r.stop_commanded_s <= 2.0 * kScanPeriod + 1e-6);
    CHECK(r.standstill_s > 0);
    CHECK(r.driven_m <= r.braking_m + r.speed_at_fault_m_s * reaction_s + 0.05);  // + one 5 cm truth cell
    CHECK(r.driven_m <= r.braking_m + 0.1 + 0.05);                              // the target
    CHECK(r.run.contacts.empty());
    CHECK(r.run.reached_goal);
    REQUIRE_FALSE(r.alarm_order.empty());
    CHECK(r.alarm_order.front() == (laser ? "laserLost" : "motorSilent"));
    CHECK(r.run.truth.back().alarms.empty());
    WARN(f.name << ": stop commanded after " << r.stop_commanded_s * 1000 << " ms, standstill after " << r.standstill_s * 1000
                << " ms, " << r.driven_m << " m driven (braking distance " << r.braking_m << " m)");
  }
}

TEST_CASE("positioning faults and bad telegrams: the gap bridged by odometry, the box seen and avoided, never stuck",
          "[integration][faults]") {
  for (const auto& f : server::standardFaults()) {
    const bool link = f.fault == Fault::Stall || f.fault == Fault::CloseConnection;
    if (f.device != sim::Device::Nav200 && link) continue;
    const auto r = trial(f);
    INFO(f.name << ": " << r.describe());
    REQUIRE(r.fault_at_s > 0);
    CHECK(r.run.contacts.empty());
    CHECK(r.run.reached_goal);
    // Never stopped for want of a fix over a gap of 2 s: at most slowed while dead reckoning.
    CHECK_FALSE(saw(r, "positionLost"));
    CHECK_FALSE(saw(r, "noProgress"));
    // A laser whose telegrams are all corrupt for a second is a laser without scans: it stops.
    if (f.device == sim::Device::Lms151 && f.fault == Fault::CorruptChecksum) CHECK(saw(r, "laserLost"));
    CHECK(r.run.truth.back().alarms.empty());
    WARN(f.name << ": " << r.describe());
  }
}

TEST_CASE("ten NAV200 blips of 0.1 s in one mission: no alarm, no brake, the same time as without", "[integration][faults]") {
  server::FaultTrialOptions o;
  o.drop_box = false;
  const auto clean = server::runFaultTrial(o);
  for (int i = 0; i < 10; ++i) o.nav200_blips_s.push_back(2.0 + 1.5 * i);
  const auto r = server::runFaultTrial(o);
  INFO(r.describe() << " / without blips " << clean.run.duration_s << " s");
  REQUIRE(clean.run.reached_goal);
  CHECK(r.run.reached_goal);
  CHECK(r.alarm_order.empty());
  // No brake: between the start's acceleration and the goal's braking, the true speed never dips.
  double slowest = 10.0;
  for (const auto& s : r.run.truth) {
    if (s.pose.x > 3.0 && s.pose.x < 21.0) slowest = std::min(slowest, s.speed_m_s);
  }
  CHECK(slowest > 0.95);
  CHECK(r.run.duration_s <= clean.run.duration_s * 1.02 + 0.1);
  WARN("ten NAV200 blips: " << r.run.duration_s << " s against " << clean.run.duration_s << " s without; slowest " << slowest << " m/s");
}

TEST_CASE("a person pacing across the way: the mission completes or fails with a reason, never spins for good",
          "[integration][faults]") {
  // The case reported against round 1 (agv-2 of the shipped warehouse, from where it stood when
  // it spun, to B-east, a walker pacing x = 11 across aisle B at 1 m/s).
  sim::Scenario sc = server::loadScenario(AGV_SOURCE_DIR "/docker/scenarios/warehouse.json", 1);
  sim::VehicleSpec v = sc.vehicles.at(1);
  REQUIRE(v.name == "agv-2");
  v.start = {9.82, 8.6, -0.84};
  v.goal = sim::SimPose{16.5, 8.4, 0.0};  // B-east
  sc.vehicles = {v};
  sim::MovingObstacle walker;
  walker.radius_m = 0.25;
  walker.speed_m_s = 1.0;
  walker.waypoints = {{11.0, 7.5}, {11.0, 9.3}};
  sc.moving = {walker};
  sc.boxes.clear();
  sc.timeout_s = 120.0;
  server::SimRunOptions o;
  o.seed = 1;
  const auto r = server::runScenario(sc, o).vehicles.at(0);
  INFO(r.failure_reason << " after " << r.duration_s << " s");
  const server::FaultPolicy policy;
  // Ended by itself, well within the run's limit: arrived, or failed with a reason no later than
  // the progress watchdog's limit after the last time it moved.
  CHECK((r.reached_goal || !r.failure_reason.empty()));
  CHECK(r.failure_reason.find("timeout") == std::string::npos);
  CHECK(r.duration_s < policy.progress_fail_s + 60.0);
  CHECK(r.collisions - r.moving_obstacle_collisions == 0);
  WARN("person pacing across aisle B: " << (r.reached_goal ? "arrived" : "failed: " + r.failure_reason) << " after " << r.duration_s
                                        << " s");
}

TEST_CASE("a passage the planner allows but the vehicle cannot turn into: it takes the way ahead as impassable and goes round",
          "[integration][faults]") {
  // The shipped warehouse's west corridor is 0.9 m wide (the planner's inflation lets a centre
  // through it) and meets aisle B at a right angle, where a vehicle 0.8 m x 0.6 m cannot turn
  // into it. From B-west to A-west the shortest way leads through it; it failed the goal after
  // 30 s without progress (fleet runs of the 3-vehicle site, seeds 4 and 6).
  sim::Scenario sc = server::loadScenario(AGV_SOURCE_DIR "/docker/scenarios/warehouse.json", 1);
  sim::VehicleSpec v = sc.vehicles.at(1);
  v.start = {2.0, 8.4, 0.0};                 // B-west
  v.goal = sim::SimPose{2.0, 4.8, 0.0};      // A-west
  sc.vehicles = {v};
  sc.boxes.clear();
  sc.timeout_s = 120.0;
  server::SimRunOptions o;
  o.seed = 1;
  std::string log;
  o.log = [&](std::size_t, double, const std::string& line) { log += line + "\n"; };
  const auto r = server::runScenario(sc, o).vehicles.at(0);
  INFO(r.failure_reason << " after " << r.duration_s << " s\n" << log);
  CHECK(r.reached_goal);
  CHECK(r.collisions == 0);
  // It went round: the corridor was taken as impassable, and the way driven is the long one
  // (east round the rack row, about 12 m, against 4 m through the corridor).
  CHECK(log.find("taken as impassable") != std::string::npos);
  CHECK(r.path_length_m > 8.0);
}
