// The stream's per-client queue: what a slow WebSocket client gets (agvd's StreamSubscriber).
#include <catch2/catch.hpp>

#include <string>

#include "agv/server/stream.hpp"

using agv::server::StreamFrame;
using agv::server::StreamSubscriber;

namespace {

StreamFrame text(const std::string& topic, bool supersedable, int n) {
  return {false, "{\"topic\":\"" + topic + "\",\"n\":" + std::to_string(n) + "}", topic, supersedable};
}

std::uint64_t seqOf(const StreamFrame& f) {
  if (f.binary) {
    std::uint64_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(f.data[static_cast<std::size_t>(4 + i)])) << (8 * i);
    return v;
  }
  const auto colon = f.data.find(':'), comma = f.data.find(',');
  return std::stoull(f.data.substr(colon + 1, comma - colon - 1));
}

}  // namespace

TEST_CASE("every frame is numbered: text frames start with seq, binary ones carry it at bytes 4..7") {
  StreamSubscriber s(16);
  std::uint64_t dropped = 0;
  REQUIRE(s.push(text("vehicles", true, 1), dropped));
  StreamFrame grid{true, std::string(24, '\0'), "grid", false};
  grid.data.replace(0, 4, "AGVG");
  REQUIRE(s.push(grid, dropped));
  const auto frames = s.take(std::chrono::milliseconds(0));
  REQUIRE(frames.size() == 2);
  CHECK(frames[0].data.rfind("{\"seq\":1,\"topic\":\"vehicles\"", 0) == 0);
  CHECK(seqOf(frames[1]) == 2);
  CHECK(frames[1].data.substr(0, 4) == "AGVG");
}

TEST_CASE("a slow client: superseded frames are dropped first, the others are kept") {
  StreamSubscriber s(8);
  std::uint64_t dropped = 0;
  for (int i = 0; i < 3; ++i) REQUIRE(s.push(text("missions", false, i), dropped));
  for (int i = 0; i < 50; ++i) REQUIRE(s.push(text("vehicles", true, i), dropped));  // 10 Hz for 5 s, unread
  CHECK(dropped > 0);
  const auto frames = s.take(std::chrono::milliseconds(0));
  CHECK(frames.size() <= 8);
  int missions = 0;
  for (const auto& f : frames) missions += f.topic == "missions" ? 1 : 0;
  CHECK(missions == 3);  // never dropped
  CHECK(frames.back().data.find("\"n\":49") != std::string::npos);  // the newest pose is there
  CHECK(seqOf(frames.back()) == 53);  // the gap in seq shows what was dropped
  CHECK_FALSE(s.closed());
}

TEST_CASE("a client still behind when nothing can be dropped is closed, and never blocks the sender") {
  StreamSubscriber s(8);
  std::uint64_t dropped = 0;
  for (int i = 0; i < 8; ++i) REQUIRE(s.push(text("grid", false, i), dropped));
  CHECK_FALSE(s.push(text("grid", false, 8), dropped));
  CHECK(s.closed());
  CHECK_FALSE(s.push(text("grid", false, 9), dropped));  // closed: refused at once
  // The session thread wakes up and sees the close.
  (void)s.take(std::chrono::milliseconds(1000));
  CHECK(s.closed());
}

TEST_CASE("topics: a client gets only what it subscribed to") {
  StreamSubscriber s(8);
  CHECK_FALSE(s.wants("vehicles"));
  s.setTopics({"vehicles", "grid"});
  CHECK(s.wants("vehicles"));
  CHECK(s.wants("grid"));
  CHECK_FALSE(s.wants("scans"));
}
