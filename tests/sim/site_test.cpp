// The simulated site end to end: the real drivers over loopback TCP read scans ray cast in the
// world and poses of the vehicle, and their wheel commands move the vehicle in the world.
#include "agv/sim/site.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <thread>

#include "agv/devices/motor/motor_driver.hpp"
#include "agv/devices/nav200/nav200_driver.hpp"
#include "agv/devices/sick/lms151_driver.hpp"

using namespace agv;
using namespace agv::sim;
using namespace std::chrono_literals;

TEST_CASE("drivers see the simulated world and drive the vehicle in it", "[sim][site]") {
  OccupancyGrid g(200, 120, 0.05);  // 10 x 6 m, walls all round
  for (int x = 0; x < 200; ++x) g.setCost({x, 0}, planner::kLethalCost), g.setCost({x, 119}, planner::kLethalCost);
  for (int y = 0; y < 120; ++y) g.setCost({0, y}, planner::kLethalCost), g.setCost({199, y}, planner::kLethalCost);
  World world(g);
  for (Point2 r : {Point2{0.1, 0.1}, Point2{9.9, 0.1}, Point2{9.9, 5.9}, Point2{0.1, 5.9}}) world.addReflector(r);
  world.addBox({{7.0, 2.6}, {7.4, 3.4}});  // hidden: not on any map
  SimVehicle v;
  v.name = "agv-1";
  v.pose = {2.0, 3.0, 0.0};
  world.addVehicle(v);
  SiteOptions options;
  options.nav200.position_noise_m = 0.001;
  options.nav200.heading_noise_rad = 0.0005;
  options.lockstep = true;  // the world moves only when the test advances it: no wall clock
  Site site(std::move(world), options);
  const auto& endpoints = site.start();
  REQUIRE(endpoints.size() == 1);

  devices::sick::Lms151Config lc;
  lc.endpoint = endpoints[0].lms151;
  devices::sick::Lms151Driver lms(lc);
  std::optional<devices::sick::LaserScan> scan;
  for (int i = 0; i < 50 && !scan; ++i) {
    site.triggerScans();
    scan = lms.poll(100ms);
  }
  REQUIRE(scan.has_value());
  // Straight ahead from the scanner (2.3, 3.0): the hidden box at x = 7.0.
  const std::size_t ahead = scan->ranges_m.size() / 2;
  CHECK(scan->ranges_m[ahead] == Approx(7.0 - 2.3).margin(0.06));
  // To the left (90 deg): the north wall's face at y = 5.95.
  const std::size_t left = ahead + static_cast<std::size_t>(std::lround(std::numbers::pi / 2 / scan->angle_increment_rad));
  CHECK(scan->ranges_m[left] == Approx(5.95 - 3.0).margin(0.06));

  devices::nav200::Nav200Config nc;
  nc.endpoint = endpoints[0].nav200;
  devices::nav200::Nav200Driver nav(nc);
  std::optional<devices::nav200::Nav200Pose> pose;
  for (int i = 0; i < 50 && !(pose && pose->valid); ++i) pose = nav.poll(100ms);
  INFO(nav.lastError() << " state " << devices::toString(nav.state()) << " poses " << nav.stats().poses
                        << " invalid " << nav.stats().invalid_poses << " sent " << site.nav200(0).posesSent());
  REQUIRE(pose.has_value());
  CHECK(pose->valid);
  CHECK(pose->x_m == Approx(2.0).margin(0.01));
  CHECK(pose->reflectors == 4);

  devices::motor::MotorConfig mc;
  mc.endpoint = endpoints[0].motor;
  mc.geometry.wheel_radius_m = 0.1;
  mc.geometry.gear_ratio = 10.0;
  devices::motor::MotorDriver motor(mc);
  REQUIRE(motor.poll().has_value());
  for (int i = 0; i < 75; ++i) {  // 0.5 m/s for 1.5 s of the world's time, ramps included
    REQUIRE(motor.setWheelSpeeds(0.5, 0.5));
    site.advance(0.02);
  }
  motor.shutdown();
  site.advance(0.3);
  const SimPose truth = site.withWorld([](World& w) { return w.vehicles()[0].pose; });
  // 0.5 m/s for 1.5 s, less half the ramp up and plus half the ramp down (each 0.5 m/s in
  // accel_ms = decel_ms): 0.75 m from x = 2.0, within a step's travel.
  INFO("x " << truth.x << " accel " << mc.accel_ms << " ms decel " << mc.decel_ms << " ms");
  CHECK(truth.x == Approx(2.0 + 0.5 * 1.5 - 0.25 * (mc.accel_ms - mc.decel_ms) / 1000.0).margin(0.03));
  CHECK(truth.y == Approx(3.0).margin(0.01));
  // The NAV200 reports where the vehicle went.
  pose.reset();
  for (int i = 0; i < 50 && !(pose && pose->valid); ++i) {
    site.advance(0.02);
    pose = nav.poll(100ms);
  }
  REQUIRE(pose.has_value());
  CHECK(pose->x_m == Approx(truth.x).margin(0.01));
  CHECK_FALSE(site.withWorld([](World& w) { return w.collides(0); }));
  site.stop();
}
