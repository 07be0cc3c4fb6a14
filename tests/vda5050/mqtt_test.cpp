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
  Inbox inbox, late_inbox;  // before the clients: their network threads write here until stopped
  MqttClient a(options(broker, "a")), b(options(broker, "b"));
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
  late.onMessage([&](const std::string& t, const std::string& p) { late_inbox.add(t, p); });
  late.subscribe("uagv/v2/m/s1/connection", 1);
  late.start();
  REQUIRE(eventually([&] { return late_inbox.size() == 1; }));
  CHECK(late_inbox.at(0).second == "ONLINE");
}

TEST_CASE("mqtt: the broker going away and coming back: the client reconnects and subscribes again") {
  agv::test::MosquittoBroker broker;
  // The inbox and counter outlive the clients: QoS 1 messages still in flight when the test
  // ends are delivered by sub's network thread until its destructor stops it (CI once aborted
  // on a double free when the inbox went first).
  Inbox inbox;
  std::atomic<int> downs{0};
  MqttClient pub(options(broker, "pub")), sub(options(broker, "sub"));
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

TEST_CASE("mqtt: four threads publishing while the broker goes away twice: nothing breaks, and what is sent after arrives in order") {
  agv::test::MosquittoBroker broker;
  Inbox inbox;
  MqttClient pub(options(broker, "busy")), sub(options(broker, "listener"));
  sub.onMessage([&](const std::string& t, const std::string& p) { inbox.add(t, p); });
  sub.subscribe("busy/#", 1);
  pub.start();
  sub.start();
  REQUIRE(eventually([&] { return pub.connected() && sub.connected(); }));
  std::atomic<bool> done{false};
  std::atomic<long> accepted{0}, refused{0};
  std::vector<std::thread> publishers;
  for (int k = 0; k < 4; ++k) {
    publishers.emplace_back([&, k] {
      for (long i = 0; !done; ++i) {
        (pub.publish("busy/" + std::to_string(k), std::to_string(i), static_cast<int>(i % 2), false) ? accepted : refused)++;
        if (i % 64 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    });
  }
  for (int round = 0; round < 2; ++round) {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    broker.stop();
    REQUIRE(eventually([&] { return !pub.connected() && !sub.connected(); }));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    broker.start();
    REQUIRE(eventually([&] { return pub.connected() && sub.connected(); }, std::chrono::seconds(15)));
  }
  done = true;
  for (auto& t : publishers) t.join();
  CHECK(accepted > 0);
  CHECK(refused > 0);  // while the broker was away publish said so
  // After the storm, the link works and keeps order (one publisher, QoS 1, one topic). The
  // QoS 1 backlog the library re-sends after a reconnect arrives first: wait for it to settle.
  std::size_t seen = inbox.size();
  REQUIRE(eventually([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const std::size_t now = inbox.size();
    const bool settled = now == seen;
    seen = now;
    return settled;
  }, std::chrono::seconds(30)));
  for (int i = 0; i < 50; ++i) REQUIRE(pub.publish("busy/ordered", std::to_string(i), 1, false));
  std::vector<std::string> ordered;
  REQUIRE(eventually([&] {
    ordered.clear();
    for (std::size_t i = seen; i < inbox.size(); ++i) {
      const auto m = inbox.at(i);
      if (m.first == "busy/ordered") ordered.push_back(m.second);
    }
    return ordered.size() >= 50;
  }));
  REQUIRE(ordered.size() == 50);
  for (int i = 0; i < 50; ++i) CHECK(ordered[static_cast<std::size_t>(i)] == std::to_string(i));
}

TEST_CASE("mqtt: a client's last will is published by the broker when its link is lost, not on a clean stop") {
  agv::test::MosquittoBroker broker;
  Inbox inbox;
  MqttClient watcher(options(broker, "watcher"));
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
