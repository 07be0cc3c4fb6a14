#include "agv/devices/nav200/nav200_codec.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

using namespace agv::devices::nav200;

namespace {
std::vector<std::uint8_t> bytes(std::initializer_list<int> list) {
  std::vector<std::uint8_t> out;
  for (int b : list) out.push_back(static_cast<std::uint8_t>(b));
  return out;
}
}  // namespace

TEST_CASE("NAV200 command frames match the computed test frames", "[devices][nav200]") {
  CHECK(encode(enterStandby()) == bytes({0x02, 0x05, 0x53, 0x41, 0x15}));
  CHECK(encode(enterPositioning()) == bytes({0x02, 0x05, 0x50, 0x41, 0x16}));
  CHECK(encode(enterPositioningWithInput(4)) == bytes({0x02, 0x06, 0x50, 0x4e, 0x04, 0x1e}));
  CHECK(encode(getPosition()) == bytes({0x02, 0x05, 0x50, 0x50, 0x07}));
  CHECK(encode(getPositionWithSpeed(100, -50)) == bytes({0x02, 0x09, 0x50, 0x76, 0x64, 0x00, 0xce, 0xff, 0x78}));
  CHECK(encode(getPositionWithSpeedAbsolute(100, 0, 1000)) ==
        bytes({0x02, 0x0b, 0x50, 0x56, 0x64, 0x00, 0x00, 0x00, 0xe8, 0x03, 0x80}));
  CHECK(encode(selectNearestReflectors(8)) == bytes({0x02, 0x06, 0x50, 0x43, 0x08, 0x1f}));
  CHECK(encode(setActionRadii(1000, 30000)) ==
        bytes({0x02, 0x0d, 0x50, 0x4f, 0xe8, 0x03, 0x00, 0x00, 0x30, 0x75, 0x00, 0x00, 0xbe}));
  CHECK(encode(changeLayer(0)) == bytes({0x02, 0x06, 0x50, 0x4c, 0x00, 0x18}));
  CHECK(encode(setReflectorRadius(0, 45)) == bytes({0x02, 0x07, 0x52, 0x53, 0x00, 0x2d, 0x29}));
  CHECK(encode(enterUpload()) == bytes({0x02, 0x05, 0x55, 0x41, 0x13}));
  CHECK(encode(uploadNextReflector(0)) == bytes({0x02, 0x06, 0x55, 0x52, 0x00, 0x03}));
  CHECK(encode(requestVersion()) == bytes({0x02, 0x05, 0x53, 0x56, 0x02}));
  CHECK(encode(requestSerialNumber()) == bytes({0x02, 0x05, 0x53, 0x53, 0x07}));
}

TEST_CASE("a position reply decodes to millimetres, heading and quality", "[devices][nav200]") {
  const auto wire = bytes({0x02, 0x11, 0x50, 0x50, 0x39, 0x30, 0x00, 0x00, 0x7b, 0xe5, 0xff, 0xff, 0x00, 0x40, 0x50,
                           0x05, 0x91});
  const DecodeResult r = decodeFrame(wire);
  REQUIRE(r.status == FrameStatus::Ok);
  CHECK(r.consumed == wire.size());
  std::string error;
  const auto pose = decodePose(r.frame, error);
  REQUIRE(pose.has_value());
  CHECK(pose->x_mm == 12345);
  CHECK(pose->y_mm == -6789);
  CHECK(pose->headingRad() == Approx(std::numbers::pi / 2));
  CHECK(pose->quality == 80);
  CHECK(pose->reflectors == 5);
  CHECK(pose->valid());
  CHECK(encode(poseReply(*pose)) == wire);
  Pose lost = *pose;
  lost.quality = 0xFE;
  CHECK_FALSE(lost.valid());
  CHECK(orientationFromRad(std::numbers::pi / 2) == 0x4000);
  CHECK(orientationFromRad(-std::numbers::pi / 2) == 0xC000);
}

TEST_CASE("error replies are decoded to words", "[devices][nav200]") {
  const Frame f = errorReply('P', ErrorReply{'P', 1, 7, 9});
  const DecodeResult r = decodeFrame(encode(f));
  REQUIRE(r.status == FrameStatus::Ok);
  const auto e = decodeError(r.frame);
  REQUIRE(e.has_value());
  CHECK(e->describe() == "class 1 (user software error), group 7 (positioning), 9 (no reflectors in layer) for function 'P'");
  std::string error;
  CHECK_FALSE(decodePose(r.frame, error).has_value());
  CHECK_THAT(error, Catch::Contains("answered with an error"));
  CHECK(ErrorReply{'S', 99, 0, 42}.describe() == "class 99 (unknown), group 0 (unknown), 42 (unknown) for function 'S'");
}

TEST_CASE("reflectors round-trip", "[devices][nav200]") {
  const Reflector refl{2, 17, -123456, 789012};
  const DecodeResult r = decodeFrame(encode(reflectorReply('U', 'R', refl)));
  REQUIRE(r.status == FrameStatus::Ok);
  std::string error;
  CHECK(decodeReflector(r.frame, error) == refl);
  Frame shortened = r.frame;
  shortened.data.pop_back();
  CHECK_FALSE(decodeReflector(shortened, error).has_value());
  CHECK_THAT(error, Catch::Contains("expected 10 data bytes, got 9"));
}

TEST_CASE("bad frames are errors with offsets, and the framer resynchronises", "[devices][nav200]") {
  auto good = encode(getPosition());
  auto bad = good;
  bad.back() ^= 0x01;
  const DecodeResult br = decodeFrame(bad);
  REQUIRE(br.status == FrameStatus::Error);
  CHECK(br.error_offset == 4);
  CHECK(decodeFrame(bytes({0x02, 0x03, 0x00})).status == FrameStatus::Error);  // LEN below 5
  for (std::size_t n = 1; n < good.size(); ++n) CHECK(decodeFrame(std::span(good).first(n)).status == FrameStatus::NeedMore);

  std::vector<std::uint8_t> stream = bytes({0xFF, 0x00, 0x13});
  stream.insert(stream.end(), bad.begin(), bad.end());
  const auto pose = encode(poseReply(Pose{1, 2, 3, 4, 5}));
  stream.insert(stream.end(), pose.begin(), pose.end());
  stream.insert(stream.end(), good.begin(), good.end());
  Framer framer;
  std::vector<Frame> got;
  for (std::uint8_t b : stream) {  // byte by byte, as a serial line delivers
    framer.feed(std::span(&b, 1));
    while (auto f = framer.next()) got.push_back(*f);
  }
  REQUIRE(got.size() == 2);
  CHECK(got[0].function == 'P');
  CHECK(got[0].data.size() == 12);
  CHECK(got[1] == getPosition());
  CHECK(framer.errors() >= 1);
}
