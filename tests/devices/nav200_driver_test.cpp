// The NAV200 driver against the emulator: over a pty as a serial line (19200 8E1) and over TCP.
#include "agv/devices/nav200/nav200_driver.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "agv/devices/emulators/nav200_emulator.hpp"

using namespace agv::devices;
using namespace agv::devices::nav200;
using namespace agv::devices::emulators;
using namespace std::chrono_literals;

namespace {

/// The vehicle drives along x at 0.5 m/s from (2, 3), heading 30 deg; 6 reflectors in view.
PoseSample drive(double t) { return {2.0 + 0.5 * t, 3.0, 30.0 * std::numbers::pi / 180.0, 6}; }

Nav200Config fastConfig(const std::string& endpoint) {
  Nav200Config c;
  c.endpoint = endpoint;
  c.rate_hz = 50.0;
  c.reply_timeout = 300ms;
  c.backoff_min = 20ms;
  c.backoff_max = 200ms;
  return c;
}

std::optional<Nav200Pose> waitPose(Nav200Driver& d, std::chrono::milliseconds total = 3000ms) {
  const auto deadline = std::chrono::steady_clock::now() + total;
  while (std::chrono::steady_clock::now() < deadline) {
    if (auto p = d.poll(50ms)) return p;
  }
  return std::nullopt;
}

}  // namespace

TEST_CASE("NAV200 over a serial line: start-up, poses with speed, 8 Hz", "[devices][nav200]") {
  Nav200EmulatorConfig ec;
  ec.position_noise_m = 0.002;
  Nav200Emulator emu(ec, drive);
  const std::string tty = emu.startPty();
  Nav200Config config = fastConfig("serial://" + tty + "?baud=19200&parity=even");
  config.rate_hz = 8.0;
  config.reflector_radius = 40;
  // The link's clock is the test's: the rate limit is checked on it, not on how fast a loaded
  // machine runs (the emulator's replies still come over the real serial line).
  auto link_time = std::chrono::steady_clock::now();
  config.clock = [&link_time] { return link_time; };
  Nav200Driver driver(config);
  driver.setVehicleSpeed(0.5, 0.0, 0.0);
  const auto pose = waitPose(driver);
  REQUIRE(pose.has_value());
  CHECK(driver.state() == LinkState::Up);
  CHECK(pose->valid);
  CHECK(pose->reflectors == 6);
  CHECK(pose->y_m == Approx(3.0).margin(0.02));
  CHECK(pose->heading_rad == Approx(30.0 * std::numbers::pi / 180.0).margin(0.02));
  CHECK(emu.reflectorRadius(0) == 40);  // the start-up sequence set it
  CHECK(emu.lastSpeedX() == 500);       // the speed travelled with the request
  // Rate limited to 8 Hz: no request until 125 ms of the link's time have passed since the last
  // one, then one, answered.
  for (int i = 0; i < 8; ++i) {
    const auto sent = emu.posesSent();
    link_time += 124ms;
    CHECK_FALSE(driver.poll(100ms).has_value());
    CHECK(emu.posesSent() == sent);
    link_time += 1ms;
    REQUIRE(waitPose(driver).has_value());
    CHECK(emu.posesSent() == sent + 1);
  }
}

TEST_CASE("too few reflectors or a dropout: reported as no fix", "[devices][nav200]") {
  Nav200Emulator emu({}, [](double) { return PoseSample{1, 1, 0, 2}; });
  Nav200Driver driver(fastConfig("tcp://127.0.0.1:" + std::to_string(emu.startTcp())));
  const auto pose = waitPose(driver);
  REQUIRE(pose.has_value());
  CHECK_FALSE(pose->valid);
  CHECK(pose->quality == 0xFF);
  CHECK(driver.state() == LinkState::Up);  // the link is fine, the fix is not
  CHECK(driver.stats().invalid_poses == 1);

  Nav200EmulatorConfig flaky;
  flaky.dropout_probability = 0.5;
  Nav200Emulator emu2(flaky, drive);
  Nav200Driver driver2(fastConfig("tcp://127.0.0.1:" + std::to_string(emu2.startTcp())));
  int valid = 0, invalid = 0;
  for (int i = 0; i < 40; ++i) {
    const auto p = waitPose(driver2);
    REQUIRE(p.has_value());
    (p->valid ? valid : invalid)++;
  }
  CHECK(valid > 5);
  CHECK(invalid > 5);
}

TEST_CASE("reflector layers upload and download", "[devices][nav200]") {
  Nav200Emulator emu({}, drive);
  const std::vector<Reflector> site{{0, 1, 1000, 2000}, {0, 2, -3500, 12000}, {0, 3, 25000, -400}};
  emu.setReflectors(0, site);
  Nav200Driver driver(fastConfig("tcp://127.0.0.1:" + std::to_string(emu.startTcp())));
  REQUIRE(waitPose(driver).has_value());
  CHECK(driver.uploadReflectors(0) == site);
  const std::vector<Reflector> changed{{1, 1, 500, 500}, {1, 2, 700, -900}};
  driver.downloadReflectors(1, changed);
  CHECK(emu.reflectors(1) == changed);
  CHECK(driver.uploadReflectors(1) == changed);
  CHECK(driver.uploadReflectors(5).empty());
  REQUIRE(waitPose(driver).has_value());  // back to positioning
}

TEST_CASE("the NAV200 driver survives garbage, bad checksums, stalls and drops", "[devices][nav200]") {
  Nav200Emulator emu({}, drive);
  Nav200Driver driver(fastConfig("tcp://127.0.0.1:" + std::to_string(emu.startTcp())));
  REQUIRE(waitPose(driver).has_value());
  SECTION("garbage and a corrupted reply") {
    emu.injectFault(Fault::Garbage);
    emu.injectFault(Fault::CorruptChecksum);
    for (int i = 0; i < 5; ++i) REQUIRE(waitPose(driver).has_value());
    CHECK(driver.stats().connects == 1);
  }
  SECTION("a stall: stalled, reconnect, up again") {
    emu.injectFault(Fault::Stall, 1200ms);
    bool stalled = false;
    const auto deadline = std::chrono::steady_clock::now() + 4000ms;
    while (std::chrono::steady_clock::now() < deadline && driver.stats().connects < 2) {
      driver.poll(20ms);
      stalled = stalled || driver.state() == LinkState::Stalled;
    }
    CHECK(stalled);
    REQUIRE(waitPose(driver, 5000ms).has_value());
    CHECK(driver.state() == LinkState::Up);
  }
  SECTION("a stall lasts its duration across reconnects: no pose for all of it") {
    const auto t0 = std::chrono::steady_clock::now();
    emu.injectFault(Fault::Stall, 1500ms);
    std::optional<Nav200Pose> pose;
    while (!pose && std::chrono::steady_clock::now() < t0 + 6000ms) pose = driver.poll(20ms);
    REQUIRE(pose.has_value());
    CHECK(std::chrono::steady_clock::now() - t0 >= 1500ms);
    CHECK(driver.stats().connects >= 2);  // it reconnected during the stall, and the stall held
  }
  SECTION("poll(0) never waits for a reply: the request in flight is a state") {
    emu.injectFault(Fault::Stall, 1000ms);
    for (int i = 0; i < 20; ++i) {
      const auto t = std::chrono::steady_clock::now();
      driver.poll(0ms);
      CHECK(std::chrono::steady_clock::now() - t < 150ms);  // the reply timeout is 300 ms
    }
  }
  SECTION("a dropped connection") {
    emu.injectFault(Fault::CloseConnection);
    REQUIRE(waitPose(driver, 5000ms).has_value());
    CHECK(driver.stats().connects == 2);
    CHECK_THAT(driver.lastError(), Catch::Contains("closed"));
  }
}

TEST_CASE("a serial port that does not exist: down, with the reason", "[devices][nav200]") {
  Nav200Driver driver(fastConfig("serial:///dev/nonexistent-nav200"));
  CHECK_FALSE(driver.poll(100ms).has_value());
  CHECK(driver.state() == LinkState::Down);
  CHECK_THAT(driver.lastError(), Catch::Contains("/dev/nonexistent-nav200: cannot open"));
}
