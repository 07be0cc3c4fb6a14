// The motor board driver against the Modbus slave emulator: Modbus TCP on loopback and Modbus RTU
// over a pty.
#include "agv/devices/motor/motor_driver.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <thread>

#include "agv/devices/emulators/motor_emulator.hpp"

using namespace agv::devices;
using namespace agv::devices::motor;
using namespace agv::devices::emulators;
using namespace std::chrono_literals;

namespace {

MotorConfig configFor(const std::string& endpoint) {
  MotorConfig c;
  c.endpoint = endpoint;
  c.geometry.wheel_radius_m = 0.1;
  c.geometry.gear_ratio = 10.0;
  c.accel_ms = 100;  // 0 -> 1000 r/min in 0.1 s
  c.decel_ms = 100;
  c.watchdog_ms = 300;
  c.response_timeout = 200ms;
  c.backoff_min = 20ms;
  c.backoff_max = 100ms;
  return c;
}

/// Commands `left`/`right` every 20 ms for `duration`, as a control loop would.
void drive(MotorDriver& d, double left, double right, std::chrono::milliseconds duration) {
  const auto end = std::chrono::steady_clock::now() + duration;
  while (std::chrono::steady_clock::now() < end) {
    d.setWheelSpeeds(left, right);
    std::this_thread::sleep_for(20ms);
  }
}

/// A board whose time runs only when the test says (MotorEmulatorConfig::external_clock): ramps,
/// distances and the watchdog counted in its steps, whatever the machine's load.
MotorEmulator steppedBoard() {
  MotorEmulatorConfig c;
  c.external_clock = true;
  return MotorEmulator(c);
}

/// `steps` control cycles of 20 ms on the board's clock: a command each (unless `quiet`), then
/// the board's time advanced by 20 ms.
void driveStepped(MotorDriver& d, MotorEmulator& board, double left, double right, int steps, bool quiet = false) {
  for (int i = 0; i < steps; ++i) {
    if (!quiet) REQUIRE(d.setWheelSpeeds(left, right));
    board.advance(0.02);
  }
}

}  // namespace

TEST_CASE("wheel speed conversions and fault names", "[devices][motor]") {
  WheelGeometry g;
  g.wheel_radius_m = 0.1;
  g.gear_ratio = 10.0;
  // 0.5 m/s on a 0.1 m wheel: 0.7958 turns/s, x10 gear, x60 s = 477.5 r/min.
  CHECK(rpmForSpeed(0.5, g, 3000) == 477);
  CHECK(rpmForSpeed(-0.5, g, 3000) == -477);
  CHECK(rpmForSpeed(100.0, g, 3000) == 3000);  // clamped
  CHECK(speedForRpm(477.46, g) == Approx(0.5).epsilon(1e-4));
  CHECK(distanceForCounts(4096 * 10, g) == Approx(2 * std::numbers::pi * 0.1));
  CHECK(faultNames(0x0005) == std::vector<std::string>{"over-voltage", "over-current"});
  CHECK(faultNames(0x8000) == std::vector<std::string>{"unknown fault bit 15"});
  std::uint16_t regs[8];
  const Feedback f{0x0004, 0, -123456, 7654321, -4775, 4775};
  encodeFeedback(f, regs);
  const Feedback back = decodeFeedback(regs);
  CHECK(back.counts_left == -123456);
  CHECK(back.counts_right == 7654321);
  CHECK(back.speed_left_decirpm == -4775);
}

TEST_CASE("the driver drives both wheels over Modbus", "[devices][motor]") {
  const bool rtu = GENERATE(false, true);
  CAPTURE(rtu);
  MotorEmulator emu = steppedBoard();
  const std::string endpoint = rtu ? "serial://" + emu.startRtuPty() + "?baud=115200&parity=none"
                                   : "tcp://127.0.0.1:" + std::to_string(emu.startTcp());
  MotorDriver driver(configFor(endpoint));
  REQUIRE(driver.poll().has_value());  // connected, configured and enabled ...
  emu.advance(0.02);                   // ... as the board's next cycle reports
  const auto first = driver.poll();
  INFO(driver.lastError());
  REQUIRE(first.has_value());
  CHECK(driver.state() == LinkState::Up);
  CHECK(first->enabled);
  CHECK(first->faults.empty());

  driveStepped(driver, emu, 0.5, 0.5, 20);  // 0.4 s on the board's clock
  CHECK(emu.targetRpmLeft() == 477);
  CHECK(emu.targetRpmRight() == -477);  // mirrored motor
  const auto moving = driver.poll();
  REQUIRE(moving.has_value());
  CHECK(moving->left_speed_m_s == Approx(0.5).margin(0.01));
  CHECK(moving->right_speed_m_s == Approx(0.5).margin(0.01));  // un-mirrored: forward is positive
  // 0.4 s, the first 0.048 s ramping up (1000 r/min per 0.1 s to 477): 0.5 * (0.4 - 0.024) m.
  CHECK(moving->left_distance_m == Approx(0.188).margin(0.012));
  CHECK(moving->right_distance_m == Approx(moving->left_distance_m).margin(0.002));

  driveStepped(driver, emu, 0.2, -0.2, 15);  // turn on the spot
  const auto turning = driver.poll();
  REQUIRE(turning.has_value());
  CHECK(turning->left_speed_m_s == Approx(0.2).margin(0.01));
  CHECK(turning->right_speed_m_s == Approx(-0.2).margin(0.01));
  driver.shutdown();  // commands zero
  driveStepped(driver, emu, 0, 0, 10, true);
  CHECK(emu.actualRpmLeft() == Approx(0.0).margin(1.0));
}

TEST_CASE("the command watchdog stops the wheels when the host goes quiet", "[devices][motor]") {
  MotorEmulator emu = steppedBoard();
  MotorDriver driver(configFor("tcp://127.0.0.1:" + std::to_string(emu.startTcp())));
  REQUIRE(driver.poll().has_value());
  driveStepped(driver, emu, 0.5, 0.5, 15);
  CHECK(std::abs(emu.actualRpmLeft()) > 400);
  // Quiet for 0.28 s since the last command (one step was taken after it), inside the 300 ms
  // watchdog: still driving; then past it: stopped.
  driveStepped(driver, emu, 0, 0, 13, true);
  CHECK_FALSE(emu.watchdogTripped());
  CHECK(std::abs(emu.actualRpmLeft()) > 400);
  driveStepped(driver, emu, 0, 0, 17, true);
  const auto quiet = driver.poll();
  REQUIRE(quiet.has_value());
  CHECK(quiet->watchdog_tripped);
  CHECK(quiet->left_speed_m_s == Approx(0.0).margin(0.005));
  driveStepped(driver, emu, 0.3, 0.3, 15);  // commanding again resumes
  const auto again = driver.poll();
  REQUIRE(again.has_value());
  CHECK_FALSE(again->watchdog_tripped);
  CHECK(again->left_speed_m_s == Approx(0.3).margin(0.01));
}

TEST_CASE("device faults are reported by name and stop the wheel until cleared", "[devices][motor]") {
  MotorEmulator emu;
  MotorDriver driver(configFor("tcp://127.0.0.1:" + std::to_string(emu.startTcp())));
  REQUIRE(driver.poll().has_value());
  drive(driver, 0.4, 0.4, 250ms);
  emu.setDeviceFault(true, 0x0004);
  drive(driver, 0.4, 0.4, 250ms);
  const auto faulted = driver.poll();
  REQUIRE(faulted.has_value());
  CHECK(faulted->faults == std::vector<std::string>{"left: over-current"});
  CHECK(faulted->left_speed_m_s == Approx(0.0).margin(0.005));
  CHECK(faulted->right_speed_m_s == Approx(0.4).margin(0.01));
  REQUIRE(driver.clearAlarm());
  drive(driver, 0.4, 0.4, 250ms);
  const auto cleared = driver.poll();
  REQUIRE(cleared.has_value());
  CHECK(cleared->faults.empty());
  CHECK(cleared->left_speed_m_s == Approx(0.4).margin(0.01));

  REQUIRE(driver.emergencyStop());
  std::this_thread::sleep_for(50ms);
  const auto stopped = driver.poll();
  REQUIRE(stopped.has_value());
  CHECK(stopped->emergency_stop);
  CHECK(stopped->left_speed_m_s == 0.0);  // at once, no ramp
  REQUIRE(driver.clearAlarm());
  REQUIRE(driver.enable());
  drive(driver, 0.2, 0.2, 250ms);
  CHECK(driver.poll()->left_speed_m_s == Approx(0.2).margin(0.01));
}

TEST_CASE("the motor driver survives link faults", "[devices][motor]") {
  MotorEmulator emu;
  MotorDriver driver(configFor("tcp://127.0.0.1:" + std::to_string(emu.startTcp())));
  REQUIRE(driver.poll().has_value());
  SECTION("a dropped connection: down, then reconnected") {
    emu.injectFault(Fault::CloseConnection);
    std::this_thread::sleep_for(50ms);
    std::optional<MotorState> s;
    const auto deadline = std::chrono::steady_clock::now() + 3000ms;
    bool saw_down = false;
    while (std::chrono::steady_clock::now() < deadline) {
      s = driver.poll();
      saw_down = saw_down || driver.state() == LinkState::Down;
      if (s && driver.connects() >= 2) break;
      std::this_thread::sleep_for(10ms);
    }
    CHECK(saw_down);
    REQUIRE(s.has_value());
    CHECK(driver.connects() == 2);
  }
  SECTION("a stall and a garbled reply: the request fails, the next connection works") {
    emu.injectFault(Fault::Stall, 500ms);
    CHECK_FALSE(driver.poll().has_value());
    CHECK_THAT(driver.lastError(), Catch::Contains("reading feedback failed"));
    std::this_thread::sleep_for(600ms);
    emu.injectFault(Fault::CorruptChecksum);
    std::this_thread::sleep_for(20ms);
    driver.poll();
    std::optional<MotorState> s;
    const auto deadline = std::chrono::steady_clock::now() + 3000ms;
    while (!s && std::chrono::steady_clock::now() < deadline) {
      s = driver.poll();
      std::this_thread::sleep_for(10ms);
    }
    REQUIRE(s.has_value());
    CHECK(driver.state() == LinkState::Up);
  }
}

TEST_CASE("bad motor endpoints are refused clearly", "[devices][motor]") {
  CHECK_THROWS_WITH(MotorDriver(configFor("modbus://x")), Catch::Contains("expected tcp://HOST:PORT or serial:///dev/PATH"));
  MotorDriver nowhere(configFor("serial:///dev/nonexistent-motor?baud=115200&parity=none"));
  CHECK_FALSE(nowhere.poll().has_value());
  CHECK(nowhere.state() == LinkState::Down);
  CHECK_THAT(nowhere.lastError(), Catch::Contains("cannot connect"));
  CHECK_FALSE(nowhere.setWheelSpeeds(0.1, 0.1));  // link down: refused, not thrown
}
