// The loop's fault policy (docs/devices.md), driven as a plant engineer would: a device fault
// while the vehicle drives at 1 m/s towards a box dropped 1.2 m ahead of its bumper, which it has
// not seen yet. Everything is measured in the simulated world's truth: the footprint never
// touches the box, the distance driven after a laser or motor fault stays within the braking
// distance plus two scan periods of travel, the mission resumes and completes, and the alarms
// come and go in the documented order. Lockstep, so a run replays alike.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <string>

#include "agv/server/scenario_file.hpp"
#include "agv/server/sim_runner.hpp"
#include "agv/sim/scenario.hpp"

using namespace agv;
using devices::emulators::Fault;

namespace {

constexpr double kScanPeriod = 0.04;
// The board ramps 1000 r/min per decel_ms (200 ms) at the motor: 1.047 m/s per 0.2 s at the
// wheel of 0.1 m behind a 10:1 gear.
constexpr double kBoardDecel = 1.0472 / 0.2;

/// A corridor 26 m x 6 m with reflectors every 3 m on both walls; one vehicle from x = 1.5 to
/// x = 24 along its middle at 1 m/s.
sim::Scenario corridor() {
  sim::Scenario sc;
  const double r = 0.3;
  sc.known = planner::OccupancyGrid(static_cast<int>(26.0 / r), static_cast<int>(6.0 / r), r);
  for (int x = 0; x < sc.known.width(); ++x) {
    sc.known.setCost({x, 0}, planner::kLethalCost);
    sc.known.setCost({x, sc.known.height() - 1}, planner::kLethalCost);
  }
  for (int y = 0; y < sc.known.height(); ++y) {
    sc.known.setCost({0, y}, planner::kLethalCost);
    sc.known.setCost({sc.known.width() - 1, y}, planner::kLethalCost);
  }
  for (double x = 0.5; x < 26.0; x += 3.0) {
    sc.reflectors.push_back({x, 0.32});
    sc.reflectors.push_back({x, 5.68});
  }
  sim::VehicleSpec v;
  v.name = "agv-1";
  v.start = {1.5, 3.0, 0.0};
  v.goal = sim::SimPose{24.0, 3.0, 0.0};
  v.max_speed_m_s = 1.0;
  sc.vehicles.push_back(v);
  sc.timeout_s = 90.0;
  return sc;
}

struct FaultCase {
  const char* name;
  sim::Device device;
  Fault fault;
  double seconds;
};

struct Outcome {
  server::VehicleRunResult run;
  double fault_at_s = -1.0;
  double fault_x = 0.0;       ///< the true x where the fault began
  double speed_at_fault = 0.0;
  double stop_commanded_s = -1.0;  ///< after the fault
  double standstill_s = -1.0;      ///< after the fault
  double driven_m = 0.0;           ///< from the fault to the standstill (or 3 s, if it drove on)
  std::vector<std::string> alarm_order;  ///< alarm codes in the order they first appeared
};

/// Drives the corridor; when the vehicle passes x = 6 at speed, drops a box 2.4 m wide 1.2 m
/// ahead of its bumper and (unless `fault` is empty) injects the fault.
Outcome drive(const std::optional<FaultCase>& fault, const std::vector<double>& blips = {}) {
  const sim::Scenario sc = corridor();
  server::SimRunOptions o;
  o.seed = 3;
  Outcome out;
  bool dropped = false;
  std::size_t next_blip = 0;
  o.on_step = [&](double t, sim::Site& site) {
    if (next_blip < blips.size() && t >= blips[next_blip]) {
      site.inject(0, sim::Device::Nav200, Fault::CloseConnection, std::chrono::milliseconds(100));
      ++next_blip;
    }
    if (dropped || !blips.empty()) return;
    const auto [pose, speed] = site.withWorld([](sim::World& w) { return std::pair{w.vehicles()[0].pose, w.vehicles()[0].forwardSpeed()}; });
    if (pose.x < 6.0 || speed < 0.95) return;
    dropped = true;
    const double bumper = pose.x + 0.4;
    site.withWorld([&](sim::World& w) { w.addBox({{bumper + 1.2, pose.y - 1.2}, {bumper + 1.6, pose.y + 1.2}}); });
    out.fault_at_s = t;
    out.fault_x = pose.x;
    out.speed_at_fault = speed;
    if (fault) site.inject(0, fault->device, fault->fault, std::chrono::milliseconds(static_cast<long>(fault->seconds * 1000)));
  };
  out.run = server::runScenario(sc, o).vehicles.at(0);
  const auto& truth = out.run.truth;
  for (const auto& s : truth) {
    for (const auto& a : s.alarms) {
      if (std::find(out.alarm_order.begin(), out.alarm_order.end(), a) == out.alarm_order.end()) out.alarm_order.push_back(a);
    }
    if (out.fault_at_s < 0 || s.t_s < out.fault_at_s) continue;
    if (out.stop_commanded_s < 0 && s.commanded_m_s < 1e-6) out.stop_commanded_s = s.t_s - out.fault_at_s;
    if (out.standstill_s < 0 && std::abs(s.speed_m_s) < 0.01) out.standstill_s = s.t_s - out.fault_at_s;
    if (out.standstill_s < 0 && s.t_s - out.fault_at_s <= 3.0) out.driven_m = s.pose.x - out.fault_x;
  }
  return out;
}

std::string describe(const Outcome& r) {
  std::ostringstream s;
  s << "fault at " << r.fault_at_s << " s, x " << r.fault_x << " m, " << r.speed_at_fault << " m/s; stop commanded after "
    << r.stop_commanded_s << " s, standstill after " << r.standstill_s << " s, " << r.driven_m << " m driven; reached "
    << r.run.reached_goal << " (" << r.run.failure_reason << ") in " << r.run.duration_s << " s; alarms:";
  for (const auto& a : r.alarm_order) s << " " << a;
  s << "; contacts " << r.run.contacts.size();
  return s.str();
}

}  // namespace

TEST_CASE("laser and motor faults: stop within two scan periods, never into the unseen box, then on to the goal",
          "[integration][faults]") {
  const FaultCase cases[] = {
      {"lms151 stall 2 s", sim::Device::Lms151, Fault::Stall, 2.0},
      {"lms151 switched off 2 s", sim::Device::Lms151, Fault::CloseConnection, 2.0},
      {"motor board stall 2 s", sim::Device::Motor, Fault::Stall, 2.0},
      {"motor board switched off 2 s", sim::Device::Motor, Fault::CloseConnection, 2.0},
  };
  for (const auto& c : cases) {
    const Outcome r = drive(c);
    INFO(c.name << ": " << describe(r));
    REQUIRE(r.fault_at_s > 0);
    const bool laser = c.device == sim::Device::Lms151;
    const double braking = r.speed_at_fault * r.speed_at_fault / (2.0 * kBoardDecel);
    // Laser: the loop commands zero two scan periods after the last scan. Motor: the loop cannot
    // reach the board, whose own watchdog (100 ms) stops the wheels.
    const double reaction_s = laser ? 2.0 * kScanPeriod : 0.1;
    CHECK(r.stop_commanded_s <= 2.0 * kScanPeriod + kScanPeriod + 1e-6);  // within the step after two periods
    CHECK(r.standstill_s > 0);
    CHECK(r.driven_m <= braking + r.speed_at_fault * reaction_s + 0.05);
    CHECK(r.driven_m <= braking + 0.1 + 0.05);  // the target, with one 5 cm truth cell
    CHECK(r.run.contacts.empty());
    CHECK(r.run.reached_goal);
    REQUIRE_FALSE(r.alarm_order.empty());
    CHECK(r.alarm_order.front() == (laser ? "laserLost" : "motorSilent"));
    CHECK(r.run.truth.back().alarms.empty());
    WARN(c.name << ": stop commanded after " << r.stop_commanded_s * 1000 << " ms, standstill after " << r.standstill_s * 1000
                << " ms, " << r.driven_m << " m driven (braking distance " << braking << " m)");
  }
}

TEST_CASE("positioning faults and bad telegrams: the gap bridged by odometry, the box seen and avoided, never stuck",
          "[integration][faults]") {
  const FaultCase cases[] = {
      {"nav200 stall 2 s", sim::Device::Nav200, Fault::Stall, 2.0},
      {"nav200 switched off 2 s", sim::Device::Nav200, Fault::CloseConnection, 2.0},
      {"nav200 garbage 1 s", sim::Device::Nav200, Fault::Garbage, 1.0},
      {"nav200 corrupt 1 s", sim::Device::Nav200, Fault::CorruptChecksum, 1.0},
      {"lms151 garbage 1 s", sim::Device::Lms151, Fault::Garbage, 1.0},
      {"lms151 corrupt 1 s", sim::Device::Lms151, Fault::CorruptChecksum, 1.0},
      {"motor garbage 1 s", sim::Device::Motor, Fault::Garbage, 1.0},
      {"motor corrupt 1 s", sim::Device::Motor, Fault::CorruptChecksum, 1.0},
  };
  for (const auto& c : cases) {
    const Outcome r = drive(c);
    INFO(c.name << ": " << describe(r));
    REQUIRE(r.fault_at_s > 0);
    CHECK(r.run.contacts.empty());
    CHECK(r.run.reached_goal);
    // Never stopped for want of a fix over a gap of 2 s: at most slowed while dead reckoning.
    CHECK(std::find(r.alarm_order.begin(), r.alarm_order.end(), "positionLost") == r.alarm_order.end());
    CHECK(std::find(r.alarm_order.begin(), r.alarm_order.end(), "noProgress") == r.alarm_order.end());
    CHECK(r.run.truth.back().alarms.empty());
    WARN(c.name << ": " << describe(r));
  }
}

TEST_CASE("ten NAV200 blips of 0.1 s in one mission: no alarm, no brake, the same time as without", "[integration][faults]") {
  const Outcome clean = drive(std::nullopt, {1e9});  // no drop, no blip
  std::vector<double> blips;
  for (int i = 0; i < 10; ++i) blips.push_back(2.0 + 1.5 * i);
  const Outcome r = drive(std::nullopt, blips);
  INFO(describe(r) << " / without blips " << clean.run.duration_s << " s");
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
