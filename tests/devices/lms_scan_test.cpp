// LMDscandata on real recordings (../shared/data/sick): every frame of the LMS111 CoLa B session
// and the RMS CoLa A session, re-encoding byte for byte, and CoLa A re-encodings of the binary scans.
#include "agv/devices/sick/lms_scan.hpp"

#include "agv/devices/sick/lms151_protocol.hpp"

#include <catch2/catch.hpp>
#include <filesystem>

#include "capture_file.hpp"

using namespace agv::devices::sick;
namespace fs = std::filesystem;

namespace {

const fs::path kSick = fs::path(AGV_SHARED_DATA) / "sick";

std::vector<std::uint8_t> text(std::string_view s) { return {s.begin(), s.end()}; }

}  // namespace

TEST_CASE("every frame of the real LMS111 CoLa B session decodes", "[devices][lms][recording]") {
  const auto packets = agv::devices::tools::loadCapture(kSick / "20210302_lms111.pcapng.json");
  REQUIRE(packets.size() == 277);
  std::size_t scans = 0;
  std::uint16_t last_counter = 0;
  for (const auto& p : packets) {
    const FrameResult r = decodeFrame(p.bytes);
    INFO("packet " << p.index);
    REQUIRE(r.status == FrameStatus::Ok);
    CHECK(r.consumed == p.bytes.size());  // one telegram per payload, nothing left over
    CHECK(r.telegram.dialect == Dialect::ColaB);
    CHECK(xorChecksum(std::span(p.bytes).subspan(8, p.bytes.size() - 9)) == p.bytes.back());
    CHECK(encodeFrame(r.telegram) == p.bytes);  // re-encoding gives the same bytes
    if (r.telegram.name == "LIDinputstate" && r.telegram.type == "sRA") {
      // The payload that contains 02 02 02 02.
      CHECK(r.telegram.args.size() == 12);
    }
    if (r.telegram.type != "sSN" || r.telegram.name != "LMDscandata") continue;
    DecodeError error;
    const auto scan = decodeScanData(r.telegram, error);
    INFO(error.message << " at " << error.offset);
    REQUIRE(scan.has_value());
    ++scans;
    CHECK(scan->version == 1);
    CHECK(scan->serial_number == 0x0114097A);
    CHECK(scan->scan_frequency == 5000);
    CHECK(scan->scanFrequencyHz() == 50.0);
    CHECK(scan->measurement_frequency == 360);
    CHECK(scan->encoders.empty());
    REQUIRE(scan->channels16.size() == 1);
    CHECK(scan->channels8.empty());
    const ScanChannel& dist = scan->channels16[0];
    CHECK(dist.name == "DIST1");
    CHECK(dist.scale == 1.0f);
    CHECK(dist.offset == 0.0f);
    CHECK(dist.startAngleDeg() == -45.0);
    CHECK(dist.stepDeg() == 0.5);
    CHECK(dist.values.size() == 541);
    REQUIRE(scan->time.has_value());
    CHECK(scan->time->year == 1970);
    CHECK_FALSE(scan->position.has_value());
    CHECK_FALSE(scan->device_name.has_value());
    // Counters never go back (the capture repeats a few TCP segments and lost others).
    if (scans > 1) CHECK(static_cast<std::uint16_t>(scan->telegram_counter - last_counter) < 16);
    last_counter = scan->telegram_counter;
    // Re-encoded in binary: the same bytes; re-encoded as CoLa A: decodes to the same values.
    CHECK(encodeFrame(makeScanTelegram(*scan, Dialect::ColaB)) == p.bytes);
    const auto ascii = encodeFrame(makeScanTelegram(*scan, Dialect::ColaA));
    const FrameResult ra = decodeFrame(ascii);
    REQUIRE(ra.status == FrameStatus::Ok);
    const auto again = decodeScanData(ra.telegram, error);
    REQUIRE(again.has_value());
    CHECK(again->channels16[0].values == dist.values);
    CHECK(again->telegram_counter == scan->telegram_counter);
    CHECK(again->time_since_startup_us == scan->time_since_startup_us);
    CHECK(again->time->iso8601() == scan->time->iso8601());
    CHECK(again->channels16[0].start_angle == dist.start_angle);
  }
  CHECK(scans == 175);
}

TEST_CASE("the first real scan's header and time block", "[devices][lms][recording]") {
  const auto packets = agv::devices::tools::loadCapture(kSick / "20210302_lms111.pcapng.json");
  for (const auto& p : packets) {
    const FrameResult r = decodeFrame(p.bytes);
    if (r.telegram.type != "sSN") continue;
    DecodeError error;
    const auto scan = decodeScanData(r.telegram, error);
    REQUIRE(scan.has_value());
    CHECK(p.bytes.size() == 1191);
    CHECK(scan->telegram_counter == 0xF768);
    CHECK(scan->scan_counter == 4);
    CHECK(scan->time_since_startup_us == 0x74287D59);
    CHECK(scan->channels16[0].values[0] == 0x5D);
    CHECK(scan->channels16[0].values[1] == 0x50);
    CHECK(scan->time->iso8601() == "1970-01-01T02:55:34.889000Z");
    break;
  }
}

TEST_CASE("every frame of the real CoLa A session decodes", "[devices][lms][recording]") {
  const auto packets = agv::devices::tools::loadCapture(kSick / "20221018_rms_1xxx_ascii_rms2_objects.pcapng.json");
  REQUIRE(!packets.empty());
  std::string firmware, location;
  for (const auto& p : packets) {
    const FrameResult r = decodeFrame(p.bytes);
    INFO("packet " << p.index);
    REQUIRE(r.status == FrameStatus::Ok);
    CHECK(r.consumed == p.bytes.size());
    CHECK(r.telegram.dialect == Dialect::ColaA);
    CHECK(encodeFrame(r.telegram) == p.bytes);
    if (r.telegram.type == "sRA" && r.telegram.name == "FirmwareVersion") {
      AsciiReader reader(r.telegram.args);
      REQUIRE(reader.string16(firmware));
    }
    if (r.telegram.type == "sRA" && r.telegram.name == "LocationName") {
      AsciiReader reader(r.telegram.args);
      REQUIRE(reader.string16(location));
    }
  }
  CHECK(firmware == "1.5.1.115R");
  CHECK(location == "SN 20439907");
}

TEST_CASE("the SICK documentation's ASCII scan decodes", "[devices][lms]") {
  const auto frame = text(
      "\x02sRA LMDscandata 1 1 89A27F 0 0 343 347 27477BA9 2747813B 0 0 7 0 0 1388 168 0 1 DIST1 3F800000 "
      "00000000 186A0 1388 15 8A1 8A5 8AB 8AC 8A6 8AC 8B6 8C8 8C2 8C9 8CB 8C4 8E4 8E1 8EB 8E0 8F5 908 8FC 907 906 "
      "0 0 0 0 0 0\x03");
  const FrameResult r = decodeFrame(frame);
  REQUIRE(r.status == FrameStatus::Ok);
  DecodeError error;
  const auto scan = decodeScanData(r.telegram, error);
  INFO(error.message);
  REQUIRE(scan.has_value());
  CHECK(scan->serial_number == 0x89A27F);
  CHECK(scan->telegram_counter == 0x343);
  CHECK(scan->outputs[0] == 7);
  CHECK(scan->scanFrequencyHz() == 50.0);
  REQUIRE(scan->channels16.size() == 1);
  CHECK(scan->channels16[0].startAngleDeg() == 10.0);
  CHECK(scan->channels16[0].values.size() == 21);
  CHECK(scan->channels16[0].values.front() == 0x8A1);
  CHECK(scan->channels16[0].values.back() == 0x906);
  CHECK_FALSE(scan->time.has_value());
  CHECK(encodeFrame(makeScanTelegram(*scan, Dialect::ColaA, "sRA")) == frame);
}

TEST_CASE("optional blocks: encoders, 8-bit RSSI, position, name with spaces, comment, event",
          "[devices][lms]") {
  ScanData s;
  s.serial_number = 0xABCDEF;
  s.encoders = {{123456, 7}};
  ScanChannel dist{"DIST1", 2.0f, 0.0f, -450000, 2500, {1, 2, 3, 65535}};
  ScanChannel rssi{"RSSI1", 1.0f, 0.0f, -450000, 2500, {0, 128, 255, 7}};
  s.channels16 = {dist, {"DIST2", 1.0f, 0.5f, -450000, 2500, {9, 8, 7, 6}}};
  s.channels8 = {rssi};
  s.position = ScanPosition{1.5f, -2.0f, 0.25f, 0.0f, 0.0f, 3.14f, 3, 0};
  s.device_name = "agv 1 front";
  s.comment = "aisle 7";
  s.time = ScanTime{2026, 12, 14, 19, 30, 5, 123456};
  s.event = ScanEvent{"FDIN", 42, 1000, -5};
  for (Dialect d : {Dialect::ColaA, Dialect::ColaB}) {
    const auto frame = encodeFrame(makeScanTelegram(s, d));
    const FrameResult r = decodeFrame(frame);
    REQUIRE(r.status == FrameStatus::Ok);
    DecodeError error;
    const auto back = decodeScanData(r.telegram, error);
    INFO(toString(d) << ": " << error.message);
    REQUIRE(back.has_value());
    CHECK(back->encoders.at(0).position == 123456);
    CHECK(back->channels16.size() == 2);
    CHECK(back->channels16[1].offset == 0.5f);
    CHECK(back->channel("RSSI1")->values == rssi.values);
    CHECK(back->position->rot_z == 3.14f);
    CHECK(*back->device_name == "agv 1 front");
    CHECK(*back->comment == "aisle 7");
    CHECK(back->time->iso8601() == "2026-12-14T19:30:05.123456Z");
    CHECK(back->event->type == "FDIN");
    CHECK(back->event->angle == -5);
    CHECK(encodeFrame(makeScanTelegram(*back, d)) == frame);
  }
}

TEST_CASE("truncated or padded scans are refused, never crash", "[devices][lms]") {
  ScanData s;
  s.channels16 = {{"DIST1", 1.0f, 0.0f, -450000, 5000, std::vector<std::uint16_t>(541, 1000)}};
  s.time = ScanTime{};
  for (Dialect d : {Dialect::ColaA, Dialect::ColaB}) {
    const Telegram full = makeScanTelegram(s, d);
    for (std::size_t n = 0; n < full.args.size(); n += (d == Dialect::ColaA ? 37 : 13)) {
      Telegram t = full;
      t.args.resize(n);
      DecodeError error;
      CHECK_FALSE(decodeScanData(t, error).has_value());
      CHECK_FALSE(error.message.empty());
      CHECK(error.offset <= n);
    }
    Telegram padded = full;
    padded.args.push_back(d == Dialect::ColaA ? ' ' : 0);
    padded.args.push_back(d == Dialect::ColaA ? '0' : 0);
    DecodeError error;
    CHECK_FALSE(decodeScanData(padded, error).has_value());
    CHECK_THAT(error.message, Catch::Contains("left over"));
  }
  Telegram other;
  other.type = "sRA";
  other.name = "STlms";
  DecodeError error;
  CHECK_FALSE(decodeScanData(other, error).has_value());
  CHECK_THAT(error.message, Catch::Contains("not an LMDscandata"));
}

TEST_CASE("the recorded handshake replies decode with their parsers", "[devices][lms][recording]") {
  std::size_t checked = 0;
  for (const char* file : {"20210302_lms111.pcapng.json", "20221018_rms_1xxx_ascii_rms2_objects.pcapng.json"}) {
    const auto packets = agv::devices::tools::loadCapture(kSick / file);
    for (const auto& p : packets) {
      const FrameResult r = decodeFrame(p.bytes);
      REQUIRE(r.status == FrameStatus::Ok);
      const Telegram& t = r.telegram;
      std::string error;
      INFO(file << " packet " << p.index << " " << t.type << " " << t.name);
      if (t.type == "sAN" && (t.name == "SetAccessMode" || t.name == "Run")) {
        CHECK(parseResultCode(t, error) == 1u);
        ++checked;
      } else if (t.type == "sAN" && t.name == "LMCstartmeas") {
        CHECK(parseResultCode(t, error) == 0u);
        ++checked;
      } else if (t.type == "sRA" && t.name == "SCdevicestate") {
        const auto v = parseDeviceState(t, error);
        REQUIRE(v.has_value());
        CHECK(*v <= 3);
        ++checked;
      } else if (t.type == "sRA" && (t.name == "FirmwareVersion" || t.name == "LocationName")) {
        const auto v = parseStringVariable(t, t.name.c_str(), error);
        REQUIRE(v.has_value());
        CHECK_FALSE(v->empty());
        ++checked;
      } else if (t.type == "sRA" && (t.name == "ODoprh" || t.name == "ODpwrc")) {
        CHECK(parseU32Variable(t, t.name.c_str(), error).has_value());
        ++checked;
      } else if (t.type == "sRA" && t.name == "LMPoutputRange") {
        const auto range = parseOutputRange(t, error);
        REQUIRE(range.has_value());
        CHECK(range->resolution == 5000);
        CHECK(range->start_angle == -449997);
        CHECK(range->stop_angle == 2249997);
        ++checked;
      } else if (t.type == "sEA" && t.name == "LMDscandata") {
        CHECK(parseResultCode(t, error) == 1u);
        ++checked;
      }
    }
  }
  CHECK(checked >= 14);
}

TEST_CASE("STlms reports decode in full", "[devices][lms]") {
  const std::vector<std::uint8_t> frame = text("\x02sRA STlms 7 0 8 00:34:19 A 01.01.1970 0 0 0\x03");
  const FrameResult r = decodeFrame(frame);
  REQUIRE(r.status == FrameStatus::Ok);
  std::string error;
  const auto report = parseStatusReport(r.telegram, error);
  INFO(error);
  REQUIRE(report.has_value());
  CHECK(report->status == LmsStatus::Measurement);
  CHECK_FALSE(report->temperature_out_of_range);
  CHECK(report->time == "00:34:19");
  CHECK(report->date == "01.01.1970");
  for (Dialect d : {Dialect::ColaA, Dialect::ColaB}) {
    const auto again = parseStatusReport(statusReply(d, LmsStatus::Ready), error);
    REQUIRE(again.has_value());
    CHECK(again->status == LmsStatus::Ready);
  }
  Telegram refused = errorReply(Dialect::ColaA, 4);
  refused.name = "";
  CHECK_FALSE(parseStatusReport(refused, error).has_value());
  CHECK_THAT(error, Catch::Contains("Sopas_Error_LOCALCONDITIONFAILED"));
}
