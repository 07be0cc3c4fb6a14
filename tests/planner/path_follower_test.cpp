#include "agv/planner/path_follower.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

using namespace agv::planner;

namespace {

/// Drives a unicycle with the follower's commands (perfect wheels) until arrival or `max_s`.
struct Run {
  bool arrived = false;
  double max_cross_track = 0.0;
  double rms_cross_track = 0.0;
  double duration = 0.0;
  double top_speed = 0.0;
  Pose2 end;
};

Run drive(PathFollower& f, Pose2 pose, double max_s, double obstacle_ahead = 1e9, double skip_first_s = 0.0) {
  Run run;
  const double dt = 0.02;
  double sum = 0;
  int n = 0;
  for (double t = 0; t < max_s; t += dt) {
    const DriveCommand c = f.update(pose, dt, obstacle_ahead, /*may_turn=*/true);
    if (c.arrived) {
      run.arrived = true;
      run.duration = t;
      break;
    }
    if (t >= skip_first_s) {
      run.max_cross_track = std::max(run.max_cross_track, c.cross_track_m);
      sum += c.cross_track_m * c.cross_track_m;
      ++n;
    }
    run.top_speed = std::max(run.top_speed, c.v_m_s);
    const double v = 0.5 * (c.left_m_s + c.right_m_s), w = (c.right_m_s - c.left_m_s) / 0.5;
    pose.x += v * std::cos(pose.theta + 0.5 * w * dt) * dt;
    pose.y += v * std::sin(pose.theta + 0.5 * w * dt) * dt;
    pose.theta = wrapAngle(pose.theta + w * dt);
  }
  run.rms_cross_track = n ? std::sqrt(sum / n) : 0;
  run.end = pose;
  return run;
}

/// An L-shaped grid path of 0.3 m cells: 5 m east, then 4 m north, with a 45-degree cut.
std::vector<Point2> gridL() {
  std::vector<Point2> p;
  for (int i = 0; i <= 16; ++i) p.push_back({0.15 + 0.3 * i, 0.15});
  for (int i = 1; i <= 3; ++i) p.push_back({0.15 + 0.3 * (16 + i), 0.15 + 0.3 * i});
  for (int i = 4; i <= 16; ++i) p.push_back({0.15 + 0.3 * 19, 0.15 + 0.3 * i});
  return p;
}

}  // namespace

TEST_CASE("smoothing keeps the ends, rounds corners and samples densely", "[planner][follower]") {
  const auto raw = gridL();
  const auto smooth = smoothPath(raw, 0.5, 0.05);
  REQUIRE(smooth.size() > raw.size());
  CHECK(smooth.front().x == raw.front().x);
  CHECK(smooth.back().x == raw.back().x);
  CHECK(smooth.back().y == raw.back().y);
  for (std::size_t i = 1; i < smooth.size(); ++i) {
    CHECK(std::hypot(smooth[i].x - smooth[i - 1].x, smooth[i].y - smooth[i - 1].y) <= 0.051);
  }
  // The smoothed path stays close to the grid path (corners cut by at most a few cm).
  for (const Point2 p : smooth) CHECK(projectOnPath(raw, p).distance_m < 0.06);
  CHECK(smoothPath({{0, 0}}).size() == 1);
}

TEST_CASE("the follower tracks the planned path within 5 cm at 1 m/s", "[planner][follower]") {
  FollowerOptions o;
  o.max_speed_m_s = 1.0;
  PathFollower f(o);
  f.setPath(smoothPath(gridL()), std::numbers::pi / 2);
  const Run run = drive(f, {0.15, 0.15, 0.0}, 60.0);
  REQUIRE(run.arrived);
  CHECK(run.max_cross_track <= 0.05);
  CHECK(run.rms_cross_track <= 0.02);
  CHECK(run.top_speed == Approx(1.0).margin(0.01));
  CHECK(std::hypot(run.end.x - (0.15 + 0.3 * 19), run.end.y - (0.15 + 0.3 * 16)) < 0.05);
  CHECK(std::abs(wrapAngle(run.end.theta - std::numbers::pi / 2)) < 0.06);
}

TEST_CASE("an offset start converges onto the path", "[planner][follower]") {
  PathFollower f;
  f.setPath(smoothPath({{0, 0}, {10, 0}}));
  const Run run = drive(f, {0.0, 0.3, 0.0}, 30.0, 1e9, 4.0);
  REQUIRE(run.arrived);
  CHECK(run.max_cross_track < 0.02);  // after the first 4 s
}

TEST_CASE("a path behind the vehicle: it turns on the spot first", "[planner][follower]") {
  PathFollower f;
  f.setPath(smoothPath({{0, 0}, {-3, 0}}));
  const DriveCommand c = f.update({0, 0, 0}, 0.02, 1e9, true);
  CHECK(c.v_m_s == 0.0);
  CHECK(std::abs(c.omega_rad_s) > 0.0);
  CHECK(drive(f, {0, 0, 0}, 30.0).arrived);
}

TEST_CASE("something inside the sweep circle: the turn on the spot waits, then goes ahead", "[planner][follower]") {
  FollowerOptions o;
  o.turn_wait_s = 1.0;
  PathFollower f(o);
  f.setPath(smoothPath({{0, 0}, {0, 3}}));  // 90 degrees to the left
  for (int i = 0; i < 45; ++i) {            // 0.9 s: still waiting
    const DriveCommand c = f.update({0, 0, 0}, 0.02, 1e9, /*may_turn=*/false);
    REQUIRE(c.v_m_s == 0.0);
    REQUIRE(c.omega_rad_s == 0.0);
  }
  const DriveCommand clear = f.update({0, 0, 0}, 0.02, 1e9, true);  // cleared: turns at once
  CHECK(clear.omega_rad_s > 0.0);
  CHECK(clear.v_m_s == 0.0);
  PathFollower g(o);
  g.setPath(smoothPath({{0, 0}, {0, 3}}));
  DriveCommand c;
  for (int i = 0; i < 60; ++i) c = g.update({0, 0, 0}, 0.02, 1e9, false);  // 1.2 s: turns all the same
  CHECK(c.omega_rad_s > 0.0);
}

TEST_CASE("the tracking law holds a curve of 0.4 m radius within 1 cm at the speed the curve allows", "[planner][follower]") {
  // A U-turn of 0.4 m radius between two straights: pure pursuit cut it by ~3 cm; with the
  // path's curvature fed forward (interpolated, one step ahead) it stays within millimetres.
  FollowerOptions o;
  o.max_speed_m_s = 1.0;
  PathFollower f(o);
  f.setPath(smoothPath({{0, 0}, {3, 0}, {3, 0.8}, {0, 0.8}}, 0.4, 0.05));
  const Run run = drive(f, {0, 0, 0}, 40.0);
  REQUIRE(run.arrived);
  CHECK(run.max_cross_track < 0.01);
  CHECK(run.rms_cross_track < 0.005);
}

TEST_CASE("braking: the vehicle stops along its path, and a new path ends the braking", "[planner][follower]") {
  PathFollower f;
  f.setPath(smoothPath({{0, 0}, {20, 0}}));
  Pose2 pose{0, 0, 0};
  for (int i = 0; i < 200; ++i) f.update(pose, 0.02, 1e9, true);
  REQUIRE(f.speed() > 0.9);
  f.brake();
  CHECK(f.braking());
  double last = f.speed();
  for (int i = 0; i < 100; ++i) {
    const DriveCommand c = f.update(pose, 0.02, 1e9, true);
    CHECK(c.v_m_s <= last + 1e-12);  // never faster again
    CHECK(last - c.v_m_s <= 0.8 * 0.02 + 1e-9);  // within the deceleration limit
    last = c.v_m_s;
  }
  CHECK(f.speed() == 0.0);
  f.replacePath(smoothPath({{0, 0}, {0, 5}}));
  CHECK_FALSE(f.braking());
}

TEST_CASE("blending into a new path: leaves along the heading, joins tangentially, drivable", "[planner][follower]") {
  const auto path = smoothPath({{0, 0}, {0, 5}});   // heading north
  const Pose2 from{0.05, -0.02, 1.3};                  // a little off, heading 0.27 rad right of it
  const auto blended = blendInto(from, path, 1.0);
  REQUIRE(blended.size() > 10);
  CHECK(blended.front().x == from.x);
  CHECK(blended.front().y == from.y);
  // The first step goes along the heading.
  const double first = std::atan2(blended[1].y - blended[0].y, blended[1].x - blended[0].x);
  CHECK(std::abs(wrapAngle(first - from.theta)) < 0.1);
  // From 1 m on it is the path itself.
  CHECK(blended.back().x == path.back().x);
  CHECK(blended.back().y == path.back().y);
  CHECK(maxCurvature(blended) < 1.5);
  for (std::size_t i = 1; i < blended.size(); ++i) {
    CHECK(std::hypot(blended[i].x - blended[i - 1].x, blended[i].y - blended[i - 1].y) < 0.06);
  }
  CHECK(blendInto(from, path, 10.0).empty());  // the path is shorter than that
  CHECK(maxCurvature(smoothPath({{0, 0}, {3, 0}, {3, 3}}, 0.5, 0.05)) == Approx(2.0).margin(0.2));
}

TEST_CASE("obstacles ahead slow the vehicle down and stop it inside the safety distance", "[planner][follower]") {
  FollowerOptions o;
  PathFollower f(o);
  f.setPath(smoothPath({{0, 0}, {20, 0}}));
  Pose2 pose{0, 0, 0};
  for (int i = 0; i < 200; ++i) f.update(pose, 0.02, 1e9);  // up to speed (pose held: the speed is what matters)
  const DriveCommand cruising = f.update(pose, 0.02, 1e9);
  CHECK(cruising.v_m_s > 0.9);
  const DriveCommand slowing = f.update(pose, 0.02, 0.8);
  CHECK(slowing.v_m_s < cruising.v_m_s);
  CHECK_FALSE(slowing.emergency_stop);
  const DriveCommand stop = f.update(pose, 0.02, 0.3);
  CHECK(stop.emergency_stop);
  CHECK(stop.v_m_s == 0.0);
  CHECK(stop.left_m_s == 0.0);
  CHECK(stop.right_m_s == 0.0);
}

TEST_CASE("projection onto a polyline", "[planner][follower]") {
  const std::vector<Point2> path{{0, 0}, {2, 0}, {2, 2}};
  const PathProjection p = projectOnPath(path, {1.0, 0.5});
  CHECK(p.distance_m == Approx(0.5));
  CHECK(p.along_m == Approx(1.0));
  const PathProjection q = projectOnPath(path, {2.5, 1.0});
  CHECK(q.distance_m == Approx(0.5));
  CHECK(q.along_m == Approx(3.0));
  CHECK(q.segment == 1);
}

TEST_CASE("beside the goal at the end of the path: it approaches straight instead of creeping on", "[planner][follower]") {
  // The vehicle stands 20 cm beside the path 5 cm before its end (the goal): there is no room to
  // take the offset out on the way, and at the end it must turn to the goal and drive there, not
  // creep on past the end of the path for good.
  PathFollower f;
  f.setPath(smoothPath({{0, 0}, {3, 0}}), 0.0);
  const Run run = drive(f, {2.95, 0.2, 0.0}, 40.0);
  REQUIRE(run.arrived);
  CHECK(std::hypot(run.end.x - 3.0, run.end.y) < 0.06);
  CHECK(std::abs(wrapAngle(run.end.theta)) < 0.06);
  CHECK(f.path().front().x > 2.9);  // the path followed last: the straight approach from beside the goal
}

TEST_CASE("a short path behind the vehicle (the goal 25 cm back): it turns on the spot, no loop",
          "[planner][follower]") {
  // A re-plan next to the goal can leave a path of a few decimetres that starts behind or beside
  // the vehicle. Driving that off with the tracking law draws a loop half a metre wide; the
  // vehicle must turn towards it on the spot and drive it straight.
  for (const double theta : {0.0, std::numbers::pi / 2, -2.0}) {
    PathFollower f;
    f.setPath({{0, 0}, {-0.125, 0}, {-0.25, 0}}, 0.0);
    INFO("the vehicle heading " << theta << " rad, the path going west");
    const Run run = drive(f, {0, 0, theta}, 30.0);
    REQUIRE(run.arrived);
    CHECK(run.max_cross_track < 0.05);
    CHECK(std::hypot(run.end.x + 0.25, run.end.y) < 0.06);
  }
}

TEST_CASE("standing beside its path: it sets off along a curve into it, on track from the start",
          "[planner][follower]") {
  // The vehicle came to rest 9 cm beside the start of its path, aligned with it (the wheels ran
  // on while the path was made). Driving that offset out would start 9 cm off track; it plans a
  // curve from where it stands into the path and drives that.
  PathFollower f;
  f.setPath(smoothPath({{0, 0}, {4, 0}}), 0.0);
  const Run run = drive(f, {0.05, 0.09, 0.0}, 30.0);
  REQUIRE(run.arrived);
  CHECK(run.max_cross_track < 0.02);
  CHECK(std::hypot(run.end.x - 4.0, run.end.y) < 0.05);
  CHECK(f.path().front().y == Approx(0.09));  // the path driven began where the vehicle stood
}
