// API keys in memory (KeyRing) and the throttle on failed authentications (AuthThrottle).
#include <catch2/catch.hpp>

#include <chrono>
#include <string>

#include "agv/server/auth.hpp"

using agv::server::AuthThrottle;
using agv::server::KeyRing;
using agv::server::sha256Hex;
using namespace std::chrono_literals;

TEST_CASE("the key ring finds an active key by its secret, and forgets a revoked one") {
  KeyRing ring;
  ring.add(1, "admin", "admin", sha256Hex("agv_secret_one"));
  ring.add(2, "wms", "operator", sha256Hex("agv_secret_two"));
  REQUIRE(ring.size() == 2);
  const auto a = ring.find("agv_secret_one");
  REQUIRE(a.has_value());
  CHECK(a->id == 1);
  CHECK(a->role == "admin");
  CHECK(ring.find("agv_secret_two")->name == "wms");
  CHECK_FALSE(ring.find("agv_secret_on").has_value());
  CHECK_FALSE(ring.find("").has_value());
  CHECK_FALSE(ring.find(sha256Hex("agv_secret_one")).has_value());  // the hash is not the key
  ring.remove(1);
  CHECK_FALSE(ring.find("agv_secret_one").has_value());
  CHECK(ring.find("agv_secret_two").has_value());
  // The same id again replaces, never duplicates.
  ring.add(2, "wms", "viewer", sha256Hex("agv_secret_two"));
  CHECK(ring.size() == 1);
  CHECK(ring.find("agv_secret_two")->role == "viewer");
  CHECK_THROWS(ring.add(3, "bad", "viewer", "not a hash"));
  CHECK_THROWS(ring.add(3, "bad", "viewer", std::string(64, 'G')));
}

TEST_CASE("more than 20 failures in a second refuse the address for the penalty, and only it") {
  AuthThrottle t(20, 10s);
  const auto t0 = AuthThrottle::Clock::now();
  for (int i = 0; i < 20; ++i) t.failed("10.0.0.1", t0 + i * 10ms);
  CHECK(t.refusedFor("10.0.0.1", t0 + 200ms) == 0ms);  // 20: not yet
  t.failed("10.0.0.1", t0 + 210ms);
  CHECK(t.refusedFor("10.0.0.1", t0 + 210ms) == 10s);
  CHECK(t.refusedFor("10.0.0.1", t0 + 5210ms) == 5s);
  CHECK(t.refusedFor("10.0.0.2", t0 + 300ms) == 0ms);  // another address is not refused
  CHECK(t.refusedFor("10.0.0.1", t0 + 10210ms) == 0ms);  // the penalty is over
}

TEST_CASE("failures spread over seconds are not a flood") {
  AuthThrottle t(20, 10s);
  const auto t0 = AuthThrottle::Clock::now();
  for (int i = 0; i < 200; ++i) t.failed("10.0.0.1", t0 + i * 60ms);  // ~17 per second
  CHECK(t.refusedFor("10.0.0.1", t0 + 12s) == 0ms);
}

TEST_CASE("the throttle remembers a bounded number of addresses, a refused one kept") {
  AuthThrottle t(2, 10s, 100);
  const auto t0 = AuthThrottle::Clock::now();
  for (int i = 0; i < 3; ++i) t.failed("attacker", t0);
  REQUIRE(t.refusedFor("attacker", t0) > 0ms);
  for (int i = 0; i < 1000; ++i) t.failed("10.1." + std::to_string(i / 250) + "." + std::to_string(i % 250), t0 + 2s);
  CHECK(t.refusedFor("attacker", t0 + 3s) > 0ms);
}
