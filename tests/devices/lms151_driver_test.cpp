// The LMS151 driver against the emulator over loopback TCP, in both dialects, with faults.
#include "agv/devices/sick/lms151_driver.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "agv/devices/emulators/lms151_emulator.hpp"
#include "agv/devices/io/tcp_stream.hpp"

using namespace agv::devices;
using namespace agv::devices::sick;
using namespace agv::devices::emulators;
using namespace std::chrono_literals;

namespace {

/// A round room of radius 4 m around the sensor, and a wall segment 1.5 m straight ahead.
void room(const ScanRequest& req, std::vector<float>& ranges, std::vector<float>& intensities) {
  intensities.assign(req.beams, 100.0f);
  for (std::size_t i = 0; i < req.beams; ++i) {
    const double a = req.angle_min_rad + static_cast<double>(i) * req.angle_increment_rad;
    ranges[i] = std::abs(a) < 0.1 ? 1.5f : 4.0f;
  }
}

Lms151Config configFor(int port, Dialect d) {
  Lms151Config c;
  c.endpoint = "tcp://127.0.0.1:" + std::to_string(port);
  c.dialect = d;
  c.reply_timeout = 500ms;
  c.backoff_min = 20ms;
  c.backoff_max = 200ms;
  return c;
}

std::optional<LaserScan> waitScan(Lms151Driver& driver, std::chrono::milliseconds total = 5000ms) {
  const auto deadline = std::chrono::steady_clock::now() + total;
  while (std::chrono::steady_clock::now() < deadline) {
    if (auto s = driver.poll(100ms)) return s;
  }
  return std::nullopt;
}

}  // namespace

TEST_CASE("the driver starts the emulated LMS151 and receives 25 Hz scans", "[devices][lms151]") {
  const Dialect dialect = GENERATE(Dialect::ColaA, Dialect::ColaB);
  const double resolution = GENERATE(0.25, 0.5);
  CAPTURE(toString(dialect), resolution);
  // The mirror's turns are the test's: one scan per trigger, stamped with the trigger's time, so
  // that the driver is checked on what it decodes (every scan, in order, its device time), not
  // on how fast a loaded machine runs.
  Lms151EmulatorConfig ec;
  ec.triggered = true;
  Lms151Emulator emu(ec, room);
  const int port = emu.start();
  Lms151Config config = configFor(port, dialect);
  config.resolution_deg = resolution;
  config.rssi = true;
  Lms151Driver driver(config);
  std::optional<LaserScan> first;
  for (int i = 0; i < 100 && !first; ++i) {
    emu.triggerScan(1.0);
    first = driver.poll(50ms);
  }
  REQUIRE(first.has_value());
  CHECK(driver.state() == LinkState::Up);
  CHECK(driver.appliedConfig().frequency == 2500);
  const std::size_t beams = resolution == 0.25 ? 1081 : 541;
  REQUIRE(first->ranges_m.size() == beams);
  CHECK(first->intensities.size() == beams);
  CHECK(first->angle_min_rad == Approx(-135.0 * std::numbers::pi / 180.0));
  CHECK(first->angle_increment_rad == Approx(resolution * std::numbers::pi / 180.0));
  CHECK(first->scan_period_s == Approx(0.04));
  // Straight ahead (the middle beam) the wall at 1.5 m, elsewhere the room at 4 m.
  CHECK(first->ranges_m[beams / 2] == Approx(1.5f));
  CHECK(first->ranges_m[10] == Approx(4.0f));
  CHECK(first->device_time_us == 1'000'000);
  // Ten turns of the mirror at 25 Hz: every scan arrives, in order, with its device time.
  std::uint16_t last = first->scan_counter;
  for (int i = 1; i <= 10; ++i) {
    const double t = 1.0 + 0.04 * i;
    REQUIRE(emu.triggerScan(t));
    const auto s = waitScan(driver);
    REQUIRE(s.has_value());
    CHECK(static_cast<std::uint16_t>(s->scan_counter - last) == 1);
    CHECK(s->device_time_us == static_cast<std::uint32_t>(t * 1e6));
    last = s->scan_counter;
  }
  CHECK_FALSE(driver.poll(50ms).has_value());  // no trigger, no scan: nothing made up
  CHECK(driver.stats().connects == 1);
  driver.shutdown();
  CHECK(driver.state() == LinkState::Down);
}

TEST_CASE("a free-running emulator scans at the ends of its mirror's turns, at its phase", "[devices][lms151]") {
  // An emulator a quarter, then three quarters of a turn in: its streamed scans are stamped at
  // that point of each 40 ms turn, whatever the machine's load made of the sending, so that a
  // site's scanners (and the vehicle loops that run on their scans) do not all wake at once.
  const double phase = GENERATE(0.25, 0.75);
  CAPTURE(phase);
  Lms151EmulatorConfig ec;
  ec.phase = phase;
  Lms151Emulator emu(ec, room);
  Lms151Driver driver(configFor(emu.start(), Dialect::ColaB));
  std::vector<LaserScan> scans;
  while (scans.size() < 6) {
    auto s = waitScan(driver);
    REQUIRE(s.has_value());
    scans.push_back(std::move(*s));
  }
  constexpr std::int64_t kTurnUs = 40'000;
  const auto offset = static_cast<std::int64_t>(phase * kTurnUs);
  for (std::size_t i = 0; i < scans.size(); ++i) {
    const std::int64_t t = scans[i].device_time_us;
    CAPTURE(i, t);
    // Microseconds truncated from seconds: the turn's end itself or a microsecond before it.
    const std::int64_t into = ((t - offset) % kTurnUs + kTurnUs) % kTurnUs;
    CHECK((into == 0 || into == kTurnUs - 1));
    if (i > 0) {
      const std::int64_t gap = t - static_cast<std::int64_t>(scans[i - 1].device_time_us);
      CHECK(gap > kTurnUs / 2);  // one scan per turn at most, however late a send
      CHECK(static_cast<std::uint16_t>(scans[i].scan_counter - scans[i - 1].scan_counter) == 1);
    }
  }
  driver.shutdown();
}

TEST_CASE("a wrong password is refused the way the device does", "[devices][lms151]") {
  Lms151Emulator emu({}, room);
  Lms151Config config = configFor(emu.start(), Dialect::ColaB);
  config.password = 0x12345678;
  Lms151Driver driver(config);
  CHECK_FALSE(driver.poll(300ms).has_value());
  CHECK(driver.state() == LinkState::Down);
  CHECK_THAT(driver.lastError(), Catch::Contains("SetAccessMode refused"));
}

TEST_CASE("an unsupported scan configuration is reported with the device's reason", "[devices][lms151]") {
  Lms151Emulator emu({}, room);
  Lms151Config config = configFor(emu.start(), Dialect::ColaA);
  config.frequency_hz = 50.0;
  config.resolution_deg = 0.25;
  Lms151Driver driver(config);
  CHECK_FALSE(driver.poll(300ms).has_value());
  CHECK_THAT(driver.lastError(), Catch::Contains("invalid combination of frequency and resolution"));
}

TEST_CASE("the emulator answers unknown commands and unauthorised writes with sFA", "[devices][lms151]") {
  Lms151Emulator emu({}, room);
  const int port = emu.start();
  for (Dialect d : {Dialect::ColaA, Dialect::ColaB}) {
    auto stream = io::TcpStream::connect("127.0.0.1", port, 1000ms);
    SopasFramer framer;
    auto ask = [&](const Telegram& t) {
      stream->writeAll(encodeFrame(t), 500ms);
      std::uint8_t buf[2048];
      const auto deadline = std::chrono::steady_clock::now() + 2000ms;
      while (std::chrono::steady_clock::now() < deadline) {
        if (auto r = framer.next()) return *r;
        const auto got = stream->readSome(buf, 100ms);
        if (got.status == io::ReadStatus::Ok) framer.feed(std::span(buf, got.bytes));
      }
      FAIL("no reply");
      return Telegram{};
    };
    Telegram unknown;
    unknown.dialect = d;
    unknown.type = "sRN";
    unknown.name = "NoSuchVariable";
    Telegram r = ask(unknown);
    CHECK(r.dialect == d);  // answered in the dialect of the request
    CHECK(r.type == "sFA");
    CHECK(sopasErrorCode(r) == 3);
    r = ask(setScanDataConfig(d, ScanDataConfig{}));
    CHECK(r.type == "sFA");
    CHECK(sopasErrorCode(r) == 10);  // write access denied before login
    r = ask(setAccessMode(d));
    CHECK(r.type == "sAN");
    std::string error;
    CHECK(parseResultCode(r, error) == 1u);
    r = ask(readScan(d));  // a polled scan
    CHECK(r.type == "sRA");
    CHECK(r.name == "LMDscandata");
    stream->close();
  }
}

TEST_CASE("the driver survives faults: garbage, corrupted telegrams, stalls, dropped links",
          "[devices][lms151]") {
  const Dialect dialect = GENERATE(Dialect::ColaA, Dialect::ColaB);
  CAPTURE(toString(dialect));
  Lms151Emulator emu({}, room);
  Lms151Config config = configFor(emu.start(), dialect);
  config.reconnect_periods = 10;  // 0.4 s without scans: reconnect
  Lms151Driver driver(config);
  REQUIRE(waitScan(driver).has_value());

  SECTION("garbage and a corrupted telegram are skipped; scans continue") {
    emu.injectFault(Fault::Garbage);
    emu.injectFault(Fault::CorruptChecksum);
    for (int i = 0; i < 5; ++i) REQUIRE(waitScan(driver).has_value());
    CHECK(driver.stats().connects == 1);
    CHECK(driver.stats().decode_errors >= 1);
  }
  SECTION("a stall is detected, then the driver reconnects and scans resume") {
    emu.injectFault(Fault::Stall, 1500ms);
    bool saw_stalled = false;
    const auto deadline = std::chrono::steady_clock::now() + 5000ms;
    while (std::chrono::steady_clock::now() < deadline && driver.stats().connects < 2) {
      driver.poll(20ms);
      saw_stalled = saw_stalled || driver.state() == LinkState::Stalled;
    }
    CHECK(saw_stalled);
    CHECK(driver.stats().connects >= 2);
    REQUIRE(waitScan(driver, 8000ms).has_value());
    CHECK(driver.state() == LinkState::Up);
  }
  SECTION("a dropped connection: the first retry at once, and the link is back") {
    emu.injectFault(Fault::CloseConnection);
    const auto deadline = std::chrono::steady_clock::now() + 3000ms;
    while (std::chrono::steady_clock::now() < deadline && driver.stats().connects < 2) driver.poll(10ms);
    CHECK(driver.stats().failures == 1);
    CHECK_THAT(driver.lastError(), Catch::Contains("closed"));
    REQUIRE(waitScan(driver).has_value());
    CHECK(driver.stats().connects == 2);
    CHECK(emu.connections() == 2);
  }
  SECTION("a scanner switched off for 0.6 s: refused meanwhile, down, then up again after it") {
    const auto t0 = std::chrono::steady_clock::now();
    emu.injectFault(Fault::CloseConnection, 600ms);
    bool saw_down = false;
    std::optional<LaserScan> scan;
    while (std::chrono::steady_clock::now() < t0 + 4000ms && !scan) {
      scan = driver.poll(10ms);
      saw_down = saw_down || driver.state() == LinkState::Down;
    }
    const auto back = std::chrono::steady_clock::now() - t0;
    REQUIRE(scan.has_value());
    CHECK(saw_down);
    CHECK(driver.stats().failures >= 2);  // closed, then refused at least once
    CHECK(back >= 600ms);
    CHECK(back < 600ms + 1500ms);  // backoff capped: back within about a second of the device
    CHECK(emu.connections() == 2);
  }
}

TEST_CASE("an unreachable scanner leaves the driver down, retrying", "[devices][lms151]") {
  int port = 0;
  {
    io::TcpListener probe("127.0.0.1", 0);
    port = probe.port();
  }  // nothing listens there now
  Lms151Driver driver(configFor(port, Dialect::ColaA));
  CHECK_FALSE(driver.poll(200ms).has_value());
  CHECK(driver.state() == LinkState::Down);
  CHECK_THAT(driver.lastError(), Catch::Contains("cannot connect"));
  CHECK(driver.stats().failures >= 2);  // it retried within the 200 ms (backoff 20, 40, ...)
}
