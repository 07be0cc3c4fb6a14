#include "agv/devices/sick/sopas.hpp"

#include <catch2/catch.hpp>
#include <string>

using namespace agv::devices::sick;

namespace {

std::vector<std::uint8_t> bytes(std::initializer_list<int> list) {
  std::vector<std::uint8_t> out;
  for (int b : list) out.push_back(static_cast<std::uint8_t>(b));
  return out;
}

std::vector<std::uint8_t> text(std::string_view s) { return {s.begin(), s.end()}; }

Telegram telegram(Dialect d, std::string type, std::string name, std::vector<std::uint8_t> args = {}) {
  Telegram t;
  t.dialect = d;
  t.type = std::move(type);
  t.name = std::move(name);
  t.args = std::move(args);
  return t;
}

}  // namespace

TEST_CASE("CoLa B frames match the SICK manual's test vectors", "[devices][sopas]") {
  CHECK(encodeFrame(telegram(Dialect::ColaB, "sRN", "LMDscandata")) ==
        bytes({0x02, 0x02, 0x02, 0x02, 0x00, 0x00, 0x00, 0x0F, 0x73, 0x52, 0x4E, 0x20, 0x4C, 0x4D, 0x44, 0x73,
               0x63, 0x61, 0x6E, 0x64, 0x61, 0x74, 0x61, 0x05}));
  CHECK(encodeFrame(telegram(Dialect::ColaB, "sEN", "LMDscandata", {0x01})) ==
        bytes({0x02, 0x02, 0x02, 0x02, 0x00, 0x00, 0x00, 0x11, 0x73, 0x45, 0x4E, 0x20, 0x4C, 0x4D, 0x44, 0x73,
               0x63, 0x61, 0x6E, 0x64, 0x61, 0x74, 0x61, 0x20, 0x01, 0x33}));
  CHECK(encodeFrame(telegram(Dialect::ColaB, "sMN", "SetAccessMode", {0x03, 0xF4, 0x72, 0x47, 0x44})) ==
        bytes({0x02, 0x02, 0x02, 0x02, 0x00, 0x00, 0x00, 0x17, 0x73, 0x4D, 0x4E, 0x20, 0x53, 0x65, 0x74, 0x41,
               0x63, 0x63, 0x65, 0x73, 0x73, 0x4D, 0x6F, 0x64, 0x65, 0x20, 0x03, 0xF4, 0x72, 0x47, 0x44, 0xB3}));
}

TEST_CASE("CoLa A frames match the manual", "[devices][sopas]") {
  CHECK(encodeFrame(telegram(Dialect::ColaA, "sRN", "LMDscandata")) == text("\x02sRN LMDscandata\x03"));
  CHECK(encodeFrame(telegram(Dialect::ColaA, "sEN", "LMDscandata", text("1"))) == text("\x02sEN LMDscandata 1\x03"));
}

TEST_CASE("decodeFrame splits type, name and arguments", "[devices][sopas]") {
  SECTION("CoLa B with a trailing space and no arguments") {
    const auto frame = frameColaB(text("sWA LMDscandatacfg "));
    const FrameResult r = decodeFrame(frame);
    REQUIRE(r.status == FrameStatus::Ok);
    CHECK(r.consumed == frame.size());
    CHECK(r.telegram.type == "sWA");
    CHECK(r.telegram.name == "LMDscandatacfg");
    CHECK(r.telegram.args.empty());
    CHECK(r.telegram.trailing_space);
    CHECK(encodeFrame(r.telegram) == frame);  // re-encoded byte for byte
  }
  SECTION("CoLa A with a length-prefixed string containing spaces") {
    const FrameResult r = decodeFrame(text("\x02sRA LocationName B SN 20439907\x03"));
    REQUIRE(r.status == FrameStatus::Ok);
    CHECK(r.telegram.dialect == Dialect::ColaA);
    AsciiReader reader(r.telegram.args);
    std::string name;
    REQUIRE(reader.string16(name));
    CHECK(name == "SN 20439907");
    CHECK(reader.remaining() == 0);
  }
  SECTION("sFA errors in both dialects") {
    const FrameResult a = decodeFrame(text("\x02sFA 8\x03"));
    REQUIRE(a.status == FrameStatus::Ok);
    CHECK(sopasErrorCode(a.telegram) == 8);
    CHECK(sopasErrorName(8) == "Sopas_Error_BUFFER_UNDERFLOW");
    const FrameResult b = decodeFrame(frameColaB(bytes({'s', 'F', 'A', 0x00, 0x0A})));
    REQUIRE(b.status == FrameStatus::Ok);
    CHECK(sopasErrorCode(b.telegram) == 10);
  }
  SECTION("a bad checksum is an error at the checksum byte") {
    auto frame = frameColaB(text("sRN STlms"));
    frame.back() ^= 0x55;
    const FrameResult r = decodeFrame(frame);
    REQUIRE(r.status == FrameStatus::Error);
    CHECK(r.error.offset == frame.size() - 1);
    CHECK_THAT(r.error.message, Catch::Contains("checksum"));
  }
  SECTION("incomplete frames need more bytes") {
    const auto frame = frameColaB(text("sRN STlms"));
    for (std::size_t n = 1; n < frame.size(); ++n) {
      CHECK(decodeFrame(std::span(frame).first(n)).status == FrameStatus::NeedMore);
    }
    CHECK(decodeFrame(text("\x02sRN STl")).status == FrameStatus::NeedMore);
  }
  SECTION("malformed payloads are refused with the offset") {
    const FrameResult r = decodeFrame(text("\x02xyz\x03"));
    REQUIRE(r.status == FrameStatus::Error);
    CHECK_THAT(r.error.message, Catch::Contains("not a SOPAS type"));
    const FrameResult ctl = decodeFrame(text("\x02sRN ST\x01lms\x03"));
    REQUIRE(ctl.status == FrameStatus::Error);
    CHECK(ctl.error.offset == 7);
  }
}

TEST_CASE("the framer follows the length field: payloads may contain 02 02 02 02", "[devices][sopas]") {
  // sRA LIDinputstate from the real LMS111 session, with 02 02 02 02 inside its payload.
  const auto lid = bytes({0x02, 0x02, 0x02, 0x02, 0x00, 0x00, 0x00, 0x1e, 0x73, 0x52, 0x41, 0x20, 0x4c, 0x49,
                          0x44, 0x69, 0x6e, 0x70, 0x75, 0x74, 0x73, 0x74, 0x61, 0x74, 0x65, 0x20, 0x00, 0x01,
                          0x00, 0x00, 0x00, 0x00, 0x02, 0x02, 0x02, 0x02, 0x00, 0x00, 0x21});
  const auto scancfg = frameColaB(text("sRN LMPscancfg"));
  std::vector<std::uint8_t> stream = text("garbage");
  stream.insert(stream.end(), lid.begin(), lid.end());
  stream.insert(stream.end(), scancfg.begin(), scancfg.end());
  const auto ascii = text("\x02sRA STlms 7 0 8 00:34:19 A 01.01.1970 0 0 0\x03");
  stream.insert(stream.end(), ascii.begin(), ascii.end());

  for (std::size_t chunk : {std::size_t{1}, std::size_t{3}, std::size_t{7}, stream.size()}) {
    SopasFramer framer;
    std::vector<Telegram> got;
    for (std::size_t i = 0; i < stream.size(); i += chunk) {
      framer.feed(std::span(stream).subspan(i, std::min(chunk, stream.size() - i)));
      while (auto t = framer.next()) got.push_back(*t);
    }
    INFO("chunk " << chunk);
    REQUIRE(got.size() == 3);
    CHECK(got[0].name == "LIDinputstate");
    CHECK(got[0].args.size() == 12);
    CHECK(got[1].name == "LMPscancfg");
    CHECK(got[2].dialect == Dialect::ColaA);
    CHECK(got[2].name == "STlms");
    CHECK(framer.skippedBytes() == 7);
  }
}

TEST_CASE("the framer resynchronises after a corrupted checksum", "[devices][sopas]") {
  auto bad = frameColaB(text("sSN LMDscandata 1234"));
  bad.back() ^= 0xFF;
  const auto good = frameColaB(text("sRN STlms"));
  std::vector<std::uint8_t> stream = bad;
  stream.insert(stream.end(), good.begin(), good.end());
  SopasFramer framer;
  framer.feed(stream);
  const auto t = framer.next();
  REQUIRE(t.has_value());
  CHECK(t->name == "STlms");
  CHECK(framer.errors() >= 1);
  CHECK_FALSE(framer.next().has_value());
}

TEST_CASE("an absurd CoLa B length does not stall the framer", "[devices][sopas]") {
  SopasFramer framer(4096);
  framer.feed(bytes({0x02, 0x02, 0x02, 0x02, 0x7F, 0xFF, 0xFF, 0xFF}));
  CHECK_FALSE(framer.next().has_value());
  CHECK(framer.errors() >= 1);
  CHECK(framer.buffered() < 8);  // it did not wait for 2 GB to arrive
  framer.feed(frameColaA(text("sRN STlms")));
  const auto t = framer.next();
  REQUIRE(t.has_value());
  CHECK(t->name == "STlms");
}

TEST_CASE("argument readers and writers agree in both dialects", "[devices][sopas]") {
  SECTION("CoLa A numbers: hex, signed decimal, two's complement, floats") {
    const auto input = text("9C4 +2500 -450000 FFF92230 3F800000 1 B not defined 0");
    AsciiReader r(input);
    std::uint32_t u = 0;
    std::int32_t i = 0;
    float f = 0;
    std::uint8_t b = 0;
    std::string s;
    REQUIRE(r.u32(u));
    CHECK(u == 2500);
    REQUIRE(r.i32(i));
    CHECK(i == 2500);
    REQUIRE(r.i32(i));
    CHECK(i == -450000);
    REQUIRE(r.i32(i));
    CHECK(i == -450000);
    REQUIRE(r.f32(f));
    CHECK(f == 1.0f);
    REQUIRE(r.u8(b));
    REQUIRE(r.string8(s));
    CHECK(s == "not defined");
    REQUIRE(r.u8(b));
    CHECK(r.remaining() == 0);
    CHECK_FALSE(r.u8(b));
    CHECK_THAT(r.error(), Catch::Contains("end of telegram"));
  }
  SECTION("bad ASCII numbers are refused") {
    std::uint8_t b = 0;
    const auto t1 = text("1FF"), t2 = text("XYZ"), t3 = text("-5"), t4 = text("A short");
    AsciiReader big(t1);
    CHECK_FALSE(big.u8(b));
    CHECK_THAT(big.error(), Catch::Contains("out of range"));
    AsciiReader junk(t2);
    std::uint16_t w = 0;
    CHECK_FALSE(junk.u16(w));
    CHECK_THAT(junk.error(), Catch::Contains("not a hex number"));
    AsciiReader negative(t3);
    CHECK_FALSE(negative.u16(w));
    AsciiReader longstr(t4);
    std::string s;
    CHECK_FALSE(longstr.string8(s));
  }
  SECTION("round trip of every type") {
    BinaryWriter bw;
    AsciiWriter aw;
    auto write = [](auto& w) {
      w.u8(0xAB);
      w.u16(0xBEEF);
      w.u32(0xDEADBEEF);
      w.i16(-2);
      w.i32(-450000);
      w.f32(0.1f);
      w.string16("SN 204");
      w.fixed("DIST1");
    };
    write(bw);
    write(aw);
    CHECK(std::string(aw.bytes().begin(), aw.bytes().end()) == "AB BEEF DEADBEEF FFFE FFF92230 3DCCCCCD 6 SN 204 DIST1");
    auto check = [](auto r) {
      std::uint8_t a = 0;
      std::uint16_t b = 0;
      std::uint32_t c = 0;
      std::int16_t d = 0;
      std::int32_t e = 0;
      float f = 0;
      std::string g, h;
      REQUIRE((r.u8(a) && r.u16(b) && r.u32(c) && r.i16(d) && r.i32(e) && r.f32(f) && r.string16(g) && r.fixed(5, h)));
      CHECK(a == 0xAB);
      CHECK(b == 0xBEEF);
      CHECK(c == 0xDEADBEEF);
      CHECK(d == -2);
      CHECK(e == -450000);
      CHECK(f == 0.1f);
      CHECK(g == "SN 204");
      CHECK(h == "DIST1");
      CHECK(r.remaining() == 0);
    };
    check(BinaryReader(bw.bytes()));
    check(AsciiReader(aw.bytes()));
    BinaryReader truncated(std::span(bw.bytes()).first(5));
    std::uint32_t x = 0;
    std::uint8_t y = 0;
    std::uint16_t z = 0;
    CHECK((truncated.u8(y) && truncated.u16(z)));
    CHECK_FALSE(truncated.u32(x));
    CHECK_THAT(truncated.error(), Catch::Contains("truncated"));
  }
}
