// VehicleIo: the loop never waits on a device. With the NAV200 and the motor board silent (their
// replies would take the 500 ms and 200 ms timeouts), every call the loop makes returns at once,
// scans keep coming, and the links say what happened; once the devices answer again, so does
// VehicleIo.
#include <catch2/catch.hpp>

#include <chrono>
#include <thread>

#include "agv/devices/emulators/lms151_emulator.hpp"
#include "agv/devices/emulators/motor_emulator.hpp"
#include "agv/devices/emulators/nav200_emulator.hpp"
#include "agv/vehicle/vehicle_io.hpp"

using namespace agv;
using namespace std::chrono_literals;
using devices::LinkState;
using devices::emulators::Fault;
using Clock = std::chrono::steady_clock;

namespace {

struct Devices {
  devices::emulators::Lms151Emulator lms{{}, {}};
  devices::emulators::Nav200Emulator nav{{}, [](double) { return devices::emulators::PoseSample{1.0, 2.0, 0.0, 6}; }};
  devices::emulators::MotorEmulator motor{{}};
  devices::sick::Lms151Config lms_config;
  devices::nav200::Nav200Config nav_config;
  devices::motor::MotorConfig motor_config;
  Devices() {
    lms_config.endpoint = "tcp://127.0.0.1:" + std::to_string(lms.start());
    nav_config.endpoint = "tcp://127.0.0.1:" + std::to_string(nav.startTcp());
    motor_config.endpoint = "tcp://127.0.0.1:" + std::to_string(motor.startTcp());
  }
};

template <typename Fn>
bool eventually(Fn fn, std::chrono::milliseconds within) {
  const auto deadline = Clock::now() + within;
  while (Clock::now() < deadline) {
    if (fn()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return false;
}

}  // namespace

TEST_CASE("VehicleIo: silent devices never hold up the loop", "[server][vehicle_io]") {
  Devices d;
  server::VehicleIo io(d.lms_config, d.nav_config, d.motor_config, true);
  REQUIRE(eventually([&] { return io.nextScan(50ms).has_value(); }, 10000ms));
  REQUIRE(eventually([&] { return io.takeFix(0ms).has_value(); }, 5000ms));
  REQUIRE(eventually([&] { return io.takeFeedback().has_value(); }, 5000ms));
  CHECK(io.lms151().state == LinkState::Up);
  CHECK(io.nav200().state == LinkState::Up);
  CHECK(io.motor().state == LinkState::Up);

  d.nav.injectFault(Fault::Stall, 3000ms);
  d.motor.injectFault(Fault::Stall, 3000ms);
  // For two seconds the loop runs at the scan rate: every call returns at once (the silent
  // devices' timeouts are 500 ms and 200 ms), and scans keep coming.
  Clock::duration slowest{};
  int scans = 0;
  const auto until = Clock::now() + 2000ms;
  while (Clock::now() < until) {
    if (io.nextScan(100ms)) ++scans;
    const auto t = Clock::now();
    io.takeFix(0ms);
    io.setVehicleSpeed(0.5, 0.0);
    io.command(0.1, 0.1);
    io.takeFeedback();
    slowest = std::max(slowest, Clock::now() - t);
  }
  CHECK(slowest < 100ms);
  CHECK(scans >= 25);  // 25 Hz for 2 s, with room for a loaded machine
  CHECK(io.nav200().state != LinkState::Up);
  CHECK(io.motor().state != LinkState::Up);
  CHECK_FALSE(io.nav200().error.empty());
  CHECK_FALSE(io.motor().error.empty());

  // The devices answer again: fixes and feedback come back within about a second of them.
  CHECK(eventually([&] { return io.takeFix(0ms).has_value(); }, 4000ms));
  CHECK(eventually([&] { return io.takeFeedback().has_value(); }, 4000ms));
  CHECK(eventually([&] { return io.motor().state == LinkState::Up && io.nav200().state == LinkState::Up; }, 2000ms));
}

TEST_CASE("VehicleIo: the wheels get zero when the loop goes quiet", "[server][vehicle_io]") {
  Devices d;
  server::VehicleIo io(d.lms_config, d.nav_config, d.motor_config, true);
  REQUIRE(eventually([&] { return io.takeFeedback().has_value(); }, 5000ms));
  io.command(0.5, 0.5);
  REQUIRE(eventually([&] { return d.motor.targetRpmLeft() != 0; }, 1000ms));
  // No new command: within the motor thread's 100 ms quiet limit (and the board's watchdog),
  // the targets are zero.
  CHECK(eventually([&] { return d.motor.targetRpmLeft() == 0 && d.motor.targetRpmRight() == 0; }, 1000ms));
}

TEST_CASE("VehicleIo: after an alarm reset no reading from before it shows the fault", "[server][vehicle_io]") {
  Devices d;
  server::VehicleIo io(d.lms_config, d.nav_config, d.motor_config, true);
  REQUIRE(eventually([&] { return io.takeFeedback().has_value(); }, 5000ms));
  d.motor.holdDeviceFault(true, 1u << 2, 200ms);  // an over-current whose cause lasts 200 ms
  REQUIRE(eventually([&] { auto f = io.takeFeedback(); return f && !f->faults.empty(); }, 2000ms));
  std::this_thread::sleep_for(400ms);  // the cause is gone; the board latches the alarm till reset
  // The motor thread keeps a reading of the latched fault for the loop to take, a new one every
  // 20 ms. The reset takes a reading of its own.
  for (int round = 0; round < 5; ++round) {
    std::this_thread::sleep_for(30ms);
    const auto reset = io.clearMotorAlarm();
    REQUIRE(reset.has_value());
    REQUIRE(reset->faults.empty());
    const auto next = io.takeFeedback();
    CHECK((!next || next->faults.empty()));
    if (round + 1 < 5) {  // the fault again, for the next round
      d.motor.holdDeviceFault(true, 1u << 2, 10ms);
      REQUIRE(eventually([&] { auto f = io.takeFeedback(); return f && !f->faults.empty(); }, 2000ms));
      std::this_thread::sleep_for(50ms);
    }
  }
}
