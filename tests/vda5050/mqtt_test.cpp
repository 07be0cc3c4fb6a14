// The MQTT client against a real Mosquitto on loopback: publish and subscribe, retained messages
// for late subscribers, a last will when a client's link dies, reconnects when the broker comes
// back, and broker URLs refused with what is wrong.
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "../support/mosquitto_broker.hpp"
#include "agv/vda5050/mqtt.hpp"

using agv::vda5050::MqttClient;
using agv::vda5050::MqttError;
using agv::vda5050::MqttOptions;
using agv::vda5050::parseBrokerUrl;

namespace {

/// What a client received, in order.
struct Inbox {
  std::mutex mutex;
  std::vector<std::pair<std::string, std::string>> messages;
  void add(const std::string& t, const std::string& p) {
    std::lock_guard lock(mutex);
    messages.emplace_back(t, p);
  }
  std::size_t size() {
    std::lock_guard lock(mutex);
    return messages.size();
  }
  std::pair<std::string, std::string> at(std::size_t i) {
    std::lock_guard lock(mutex);
    return messages.at(i);
  }
};

template <typename F>
bool eventually(F f, std::chrono::milliseconds within = std::chrono::seconds(10)) {
  const auto until = std::chrono::steady_clock::now() + within;
  while (std::chrono::steady_clock::now() < until) {
    if (f()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return f();
}

MqttOptions options(const agv::test::MosquittoBroker& b, std::string id) {
  MqttOptions o;
  o.broker = parseBrokerUrl(b.url());
  o.client_id = std::move(id);
  return o;
}

}  // namespace

TEST_CASE("mqtt: published messages reach a subscriber, and a retained one a subscriber that comes later") {
  agv::test::MosquittoBroker broker;
  MqttClient a(options(broker, "a")), b(options(broker, "b"));
  Inbox inbox;
  b.onMessage([&](const std::string& t, const std::string& p) { inbox.add(t, p); });
  b.subscribe("uagv/v2/+/+/state", 0);
  a.start();
  b.start();
  REQUIRE(eventually([&] { return a.connected() && b.connected(); }));
  REQUIRE(eventually([&] { a.publish("uagv/v2/m/s1/state", R"({"n":1})", 0, false); return inbox.size() > 0; }));
  CHECK(inbox.at(0).first == "uagv/v2/m/s1/state");
  CHECK(inbox.at(0).second == R"({"n":1})");
  CHECK(a.published() >= 1);

  REQUIRE(a.publish("uagv/v2/m/s1/connection", "ONLINE", 1, true));
  MqttClient late(options(broker, "late"));
  Inbox late_inbox;
  late.onMessage([&](const std::string& t, const std::string& p) { late_inbox.add(t, p); });
  late.subscribe("uagv/v2/m/s1/connection", 1);
  late.start();
  REQUIRE(eventually([&] { return late_inbox.size() == 1; }));
  CHECK(late_inbox.at(0).second == "ONLINE");
}

TEST_CASE("mqtt: the broker going away and coming back: the client reconnects and subscribes again") {
  agv::test::MosquittoBroker broker;
  MqttClient pub(options(broker, "pub")), sub(options(broker, "sub"));
  Inbox inbox;
  std::atomic<int> downs{0};
  sub.onMessage([&](const std::string& t, const std::string& p) { inbox.add(t, p); });
  sub.onConnection([&](bool up) {
    if (!up) ++downs;
  });
  sub.subscribe("t/#", 1);
  pub.start();
  sub.start();
  REQUIRE(eventually([&] { return pub.connected() && sub.connected(); }));
  CHECK_FALSE(pub.publish("", "x", 0, false));  // an empty topic is refused, not sent
  broker.stop();
  REQUIRE(eventually([&] { return !pub.connected() && !sub.connected(); }));
  CHECK(downs >= 1);
  CHECK_FALSE(pub.publish("t/a", "lost", 1, false));  // not connected: not sent, and it says so
  broker.start();
  REQUIRE(eventually([&] { return pub.connected() && sub.connected(); }, std::chrono::seconds(15)));
  CHECK(sub.connects() >= 2);
  REQUIRE(eventually([&] { pub.publish("t/a", "after", 1, false); return inbox.size() > 0; }));
  CHECK(inbox.at(0).second == "after");
}

TEST_CASE("mqtt: a client's last will is published by the broker when its link is lost, not on a clean stop") {
  agv::test::MosquittoBroker broker;
  MqttClient watcher(options(broker, "watcher"));
  Inbox inbox;
  watcher.onMessage([&](const std::string& t, const std::string& p) { inbox.add(t, p); });
  watcher.subscribe("will/#", 1);
  watcher.start();
  {
    MqttOptions o = options(broker, "clean");
    o.will = agv::vda5050::MqttWill{"will/clean", "CONNECTIONBROKEN", 1, false};
    MqttClient clean(o);
    clean.start();
    REQUIRE(eventually([&] { return clean.connected() && watcher.connected(); }));
    clean.stop();  // a clean disconnect: no will
  }
  // A client process killed (mosquitto_sub with a will, SIGKILL): the broker sees its link die.
  const std::string port = std::to_string(broker.port());
  const char* argv[] = {"/usr/bin/mosquitto_sub", "-h", "127.0.0.1", "-p", port.c_str(), "-i", "dying", "-t", "nothing",
                        "--will-topic", "will/dying", "--will-payload", "CONNECTIONBROKEN", "--will-qos", "1", nullptr};
  pid_t pid = -1;
  REQUIRE(posix_spawn(&pid, argv[0], nullptr, nullptr, const_cast<char* const*>(argv), environ) == 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  CHECK(inbox.size() == 0);  // neither the clean stop nor the connect published anything
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  REQUIRE(eventually([&] { return inbox.size() >= 1; }));
  CHECK(inbox.at(0).first == "will/dying");
  CHECK(inbox.at(0).second == "CONNECTIONBROKEN");
}

TEST_CASE("mqtt: broker URLs: tcp:// and mqtt://, the port defaulting to 1883, bad ones refused with why") {
  CHECK(parseBrokerUrl("tcp://127.0.0.1:1884").port == 1884);
  CHECK(parseBrokerUrl("mqtt://broker").host == "broker");
  CHECK(parseBrokerUrl("mqtt://broker").port == 1883);
  CHECK(parseBrokerUrl("localhost:2000").port == 2000);
  CHECK_THROWS_WITH(parseBrokerUrl("ws://host:80"), Catch::Contains("tcp:// or mqtt://"));
  CHECK_THROWS_WITH(parseBrokerUrl("tcp://host:99999"), Catch::Contains("'99999' is not a port"));
  CHECK_THROWS_WITH(parseBrokerUrl("tcp://:1883"), Catch::Contains("no host"));
}
