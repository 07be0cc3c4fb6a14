#include "agv/planner/localization.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "agv/planner/map_generator.hpp"

using namespace agv::planner;

namespace {
double gauss(SplitMix64& rng) {
  const double u1 = std::max(rng.uniform(), 1e-12), u2 = rng.uniform();
  return std::sqrt(-2 * std::log(u1)) * std::cos(2 * std::numbers::pi * u2);
}
}  // namespace

TEST_CASE("angles wrap to the range from -pi (exclusive) to pi", "[planner][localization]") {
  CHECK(wrapAngle(3 * std::numbers::pi) == Approx(std::numbers::pi));
  CHECK(wrapAngle(-std::numbers::pi) == Approx(std::numbers::pi));
  CHECK(wrapAngle(0.25) == Approx(0.25));
  CHECK(wrapAngle(-7.0) == Approx(-7.0 + 2 * std::numbers::pi));
}

TEST_CASE("odometry alone integrates arcs and grows the covariance", "[planner][localization]") {
  LocalizationOptions o;
  o.wheel_base_m = 0.5;
  Localization loc(o);
  loc.reset({0, 0, 0}, 0.0);
  const double sigma0 = loc.status(0).position_sigma_m;
  // A quarter circle of radius 1 m: left wheel on radius 0.75, right on 1.25.
  const int steps = 200;
  for (int i = 0; i < steps; ++i) {
    const double a = std::numbers::pi / 2 / steps;
    loc.predict(0.75 * a, 1.25 * a, (i + 1) * 0.01);
  }
  CHECK(loc.pose().x == Approx(1.0).margin(1e-6));
  CHECK(loc.pose().y == Approx(1.0).margin(1e-6));
  CHECK(loc.pose().theta == Approx(std::numbers::pi / 2).margin(1e-9));
  CHECK(loc.status(2.0).position_sigma_m > sigma0);
  CHECK(loc.status(2.0).dead_reckoning);  // no fix for 2 s
}

TEST_CASE("fixes and odometry fuse to better than either, and outliers are rejected", "[planner][localization]") {
  LocalizationOptions o;
  o.fix_sigma_m = 0.01;
  o.fix_sigma_rad = 0.005;
  Localization loc(o);
  SplitMix64 rng(3);
  // Truth: a straight drive at 1 m/s along a 30 deg heading; odometry with 2% scale error and noise,
  // fixes at 8 Hz with 1 cm noise, one wild outlier.
  Pose2 truth{2.0, 1.0, std::numbers::pi / 6};
  loc.reset(truth, 0.0);
  const double dt = 0.02;
  double worst = 0;
  bool outlier_rejected = false;
  for (int i = 1; i <= 500; ++i) {
    const double d = 1.0 * dt;
    truth.x += d * std::cos(truth.theta);
    truth.y += d * std::sin(truth.theta);
    loc.predict(d * 1.02 + 0.0005 * gauss(rng), d * 1.02 + 0.0005 * gauss(rng), i * dt);
    if (i % 6 == 0) {
      Pose2 fix{truth.x + 0.01 * gauss(rng), truth.y + 0.01 * gauss(rng), truth.theta + 0.005 * gauss(rng)};
      if (i == 300) {
        fix.x += 2.0;  // a reflector mix-up
        outlier_rejected = !loc.correct(fix, i * dt);
      } else {
        loc.correct(fix, i * dt);
      }
    }
    if (i > 50) worst = std::max(worst, std::hypot(loc.pose().x - truth.x, loc.pose().y - truth.y));
  }
  CHECK(outlier_rejected);
  CHECK(worst < 0.02);  // odometry alone would be 0.1 m off after 5 m (2% scale error)
  const LocalizationStatus s = loc.status(500 * dt);
  CHECK_FALSE(s.dead_reckoning);
  CHECK(s.fixes_rejected == 1);
  CHECK(s.fixes_accepted > 70);
  CHECK(loc.covariance().isApprox(loc.covariance().transpose()));
}

TEST_CASE("through a dropout on odometry, then back to fixes", "[planner][localization]") {
  Localization loc;
  loc.correct({0, 0, 0}, 0.0);  // the first fix starts the filter
  CHECK(loc.status(0.0).initialised);
  for (int i = 1; i <= 100; ++i) loc.predict(0.01, 0.01, i * 0.01);  // 1 m, no fixes
  LocalizationStatus s = loc.status(1.0);
  CHECK(s.dead_reckoning);
  CHECK(loc.pose().x == Approx(1.0));
  CHECK(loc.correct({1.02, 0.01, 0.0}, 1.0));  // plausible after 1 m of dead reckoning
  s = loc.status(1.0);
  CHECK_FALSE(s.dead_reckoning);
  CHECK(loc.pose().x > 1.0);
}

TEST_CASE("poses in the past are interpolated from the history", "[planner][localization]") {
  Localization loc;
  loc.reset({0, 0, 0}, 10.0);
  for (int i = 1; i <= 10; ++i) loc.predict(0.1, 0.1, 10.0 + i * 0.1);
  const auto mid = loc.poseAt(10.55);
  REQUIRE(mid.has_value());
  CHECK(mid->x == Approx(0.55).margin(1e-9));
  CHECK_FALSE(loc.poseAt(5.0).has_value());
  CHECK(loc.poseAt(99.0)->x == Approx(1.0));
}

TEST_CASE("moved while its devices were off: agreeing rejected fixes relocalize the filter", "[planner][localization]") {
  LocalizationOptions o;
  o.fix_sigma_m = 0.01;
  o.fix_sigma_rad = 0.005;
  o.relocalize_after = 5;
  Localization loc(o);
  loc.reset({2.0, 1.0, 0.0}, 0.0);
  for (int i = 1; i <= 10; ++i) loc.predict(0.0, 0.0, i * 0.1);
  // The vehicle now stands 6 m away (a restarted simulation, a vehicle pushed by hand): every fix
  // says so, and they agree with each other.
  int rejected = 0;
  for (int i = 0; i < 4; ++i) rejected += loc.correct({8.0 + 0.005 * i, 3.0, 1.0}, 1.1 + 0.125 * i) ? 0 : 1;
  CHECK(rejected == 4);  // a few are outliers, as they would be for a reflector mix-up
  CHECK(loc.pose().x == Approx(2.0).margin(0.01));
  CHECK(loc.correct({8.02, 3.0, 1.0}, 1.6));  // the fifth in a row: the filter is the one that is off
  CHECK(loc.pose().x == Approx(8.02).margin(1e-9));
  CHECK(loc.pose().theta == Approx(1.0).margin(1e-9));
  CHECK(loc.status(1.6).relocalized == 1);
  CHECK(loc.correct({8.021, 3.001, 1.0}, 1.7));  // and it tracks from there

  // Outliers that disagree with each other (reflector mix-ups) never relocalize it.
  Localization b(o);
  b.reset({2.0, 1.0, 0.0}, 0.0);
  for (int i = 0; i < 20; ++i) CHECK_FALSE(b.correct({2.0 + (i % 2 ? 3.0 : -3.0), 1.0, 0.0}, 0.1 * (i + 1)));
  CHECK(b.status(2.0).relocalized == 0);
}
