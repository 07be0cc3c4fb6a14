#pragma once

// An MQTT client for VDA 5050 (libmosquitto, the Eclipse Mosquitto project's own C client).
//
// Why libmosquitto: it is the client of the broker we test against, packaged in Debian
// (libmosquitto-dev) with a stable C ABI; its threaded network loop reconnects by itself with a
// back-off, keeps the last will, and is thread-safe for publish, which is all a VDA 5050 party
// needs. Paho's C++ client would add a C++ layer over Paho C for no feature we use.
//
// One network thread per client (libmosquitto's loop): callbacks run on it and must not block.
// Subscriptions are made again on every (re)connect.

#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

struct mosquitto;
struct mosquitto_message;

namespace agv::vda5050 {

/// An error from the MQTT library at set-up (bad URL, library failure), with what was tried.
class MqttError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A broker address: "tcp://HOST:PORT" or "mqtt://HOST:PORT" (port 1883 when left out).
struct BrokerAddress {
  std::string host;
  int port = 1883;
};
/// Parses a broker URL; throws MqttError naming what is wrong.
BrokerAddress parseBrokerUrl(const std::string& url);

struct MqttWill {
  std::string topic, payload;
  int qos = 1;
  bool retain = true;
};

struct MqttOptions {
  BrokerAddress broker;
  std::string client_id;
  int keepalive_s = 15;  ///< the broker publishes the will this long x 1.5 after the link is lost
  std::optional<MqttWill> will;
};

class MqttClient {
 public:
  using MessageHandler = std::function<void(const std::string& topic, const std::string& payload)>;
  using ConnectionHandler = std::function<void(bool connected)>;

  explicit MqttClient(MqttOptions options);
  ~MqttClient();
  MqttClient(const MqttClient&) = delete;
  MqttClient& operator=(const MqttClient&) = delete;

  /// Handlers, set before start(): every message on a subscribed topic, and every change of
  /// the connection (after the subscriptions are made again on a connect).
  void onMessage(MessageHandler handler);
  void onConnection(ConnectionHandler handler);
  /// A subscription (MQTT topic filter), kept across reconnects. Before or after start().
  void subscribe(const std::string& filter, int qos);
  /// Starts the network thread and connects (and keeps reconnecting, 0.5 s to 5 s apart).
  void start();
  /// Publishes; false when not connected (nothing is queued: VDA 5050 messages are re-sent
  /// whole). Thread-safe.
  bool publish(const std::string& topic, const std::string& payload, int qos, bool retain);
  /// Disconnects cleanly (no will) and stops the thread. Idempotent.
  void stop();
  bool connected() const;
  /// Messages published and received so far, and connects made.
  std::uint64_t published() const;
  std::uint64_t received() const;
  std::uint64_t connects() const;

 private:
  static void connectCallback(mosquitto* m, void* self, int rc);
  static void disconnectCallback(mosquitto* m, void* self, int rc);
  static void messageCallback(mosquitto* m, void* self, const mosquitto_message* msg);

  MqttOptions options_;
  mosquitto* handle_ = nullptr;
  mutable std::mutex mutex_;
  MessageHandler on_message_;
  ConnectionHandler on_connection_;
  std::vector<std::pair<std::string, int>> subscriptions_;
  bool connected_ = false;
  bool started_ = false;
  std::uint64_t published_ = 0, received_ = 0, connects_ = 0;
};

}  // namespace agv::vda5050
