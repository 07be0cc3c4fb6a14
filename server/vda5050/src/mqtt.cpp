#include "agv/vda5050/mqtt.hpp"

#include <mosquitto.h>

#include <algorithm>
#include <charconv>
#include <mutex>

namespace agv::vda5050 {

namespace {

void initLibrary() {
  static std::once_flag once;
  std::call_once(once, [] { mosquitto_lib_init(); });
}

}  // namespace

BrokerAddress parseBrokerUrl(const std::string& url) {
  std::string rest = url;
  for (const char* scheme : {"tcp://", "mqtt://"}) {
    if (rest.rfind(scheme, 0) == 0) {
      rest = rest.substr(std::char_traits<char>::length(scheme));
      break;
    }
  }
  if (rest.find("://") != std::string::npos) throw MqttError("broker '" + url + "': the scheme must be tcp:// or mqtt://");
  BrokerAddress a;
  const auto colon = rest.rfind(':');
  a.host = rest.substr(0, colon);
  if (colon != std::string::npos) {
    const std::string port = rest.substr(colon + 1);
    int p = 0;
    const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), p);
    if (ec != std::errc() || end != port.data() + port.size() || p <= 0 || p > 65535) {
      throw MqttError("broker '" + url + "': '" + port + "' is not a port (1-65535)");
    }
    a.port = p;
  }
  if (a.host.empty()) throw MqttError("broker '" + url + "': no host (expected tcp://HOST:PORT)");
  return a;
}

MqttClient::MqttClient(MqttOptions options) : options_(std::move(options)) {
  initLibrary();
  handle_ = mosquitto_new(options_.client_id.empty() ? nullptr : options_.client_id.c_str(), true, this);
  if (!handle_) throw MqttError("mosquitto_new failed for client '" + options_.client_id + "'");
  mosquitto_int_option(handle_, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
  mosquitto_connect_callback_set(handle_, &MqttClient::connectCallback);
  mosquitto_disconnect_callback_set(handle_, &MqttClient::disconnectCallback);
  mosquitto_message_callback_set(handle_, &MqttClient::messageCallback);
  mosquitto_reconnect_delay_set(handle_, 1, 5, false);
  if (options_.will) {
    const auto& w = *options_.will;
    const int rc = mosquitto_will_set(handle_, w.topic.c_str(), static_cast<int>(w.payload.size()), w.payload.data(), w.qos, w.retain);
    if (rc != MOSQ_ERR_SUCCESS) throw MqttError("last will on '" + w.topic + "': " + mosquitto_strerror(rc));
  }
}

MqttClient::~MqttClient() {
  stop();
  mosquitto_destroy(handle_);
}

void MqttClient::onMessage(MessageHandler handler) {
  std::lock_guard lock(mutex_);
  on_message_ = std::move(handler);
}

void MqttClient::onConnection(ConnectionHandler handler) {
  std::lock_guard lock(mutex_);
  on_connection_ = std::move(handler);
}

void MqttClient::subscribe(const std::string& filter, int qos) {
  bool now = false;
  {
    std::lock_guard lock(mutex_);
    subscriptions_.emplace_back(filter, qos);
    now = connected_;
  }
  if (now) mosquitto_subscribe(handle_, nullptr, filter.c_str(), qos);
}

void MqttClient::start() {
  {
    std::lock_guard lock(mutex_);
    if (started_) return;
    started_ = true;
  }
  // connect_async: a broker not up yet is not an error; the loop keeps trying.
  const int rc = mosquitto_connect_async(handle_, options_.broker.host.c_str(), options_.broker.port, options_.keepalive_s);
  if (rc != MOSQ_ERR_SUCCESS && rc != MOSQ_ERR_ERRNO) {
    throw MqttError("connecting to " + options_.broker.host + ":" + std::to_string(options_.broker.port) + ": " + mosquitto_strerror(rc));
  }
  const int lrc = mosquitto_loop_start(handle_);
  if (lrc != MOSQ_ERR_SUCCESS) throw MqttError(std::string("the MQTT network thread did not start: ") + mosquitto_strerror(lrc));
}

bool MqttClient::publish(const std::string& topic, const std::string& payload, int qos, bool retain) {
  if (!connected()) return false;
  const int rc = mosquitto_publish(handle_, nullptr, topic.c_str(), static_cast<int>(payload.size()), payload.data(), qos, retain);
  if (rc != MOSQ_ERR_SUCCESS) return false;
  std::lock_guard lock(mutex_);
  ++published_;
  return true;
}

void MqttClient::stop() {
  {
    std::lock_guard lock(mutex_);
    if (!started_) return;
    started_ = false;
  }
  mosquitto_disconnect(handle_);
  mosquitto_loop_stop(handle_, false);
  std::lock_guard lock(mutex_);
  connected_ = false;
}

bool MqttClient::connected() const {
  std::lock_guard lock(mutex_);
  return connected_;
}

std::uint64_t MqttClient::published() const {
  std::lock_guard lock(mutex_);
  return published_;
}

std::uint64_t MqttClient::received() const {
  std::lock_guard lock(mutex_);
  return received_;
}

std::uint64_t MqttClient::connects() const {
  std::lock_guard lock(mutex_);
  return connects_;
}

void MqttClient::connectCallback(mosquitto* m, void* self, int rc) {
  auto* c = static_cast<MqttClient*>(self);
  if (rc != 0) return;  // refused: the loop tries again
  std::vector<std::pair<std::string, int>> subs;
  ConnectionHandler handler;
  {
    std::lock_guard lock(c->mutex_);
    c->connected_ = true;
    ++c->connects_;
    subs = c->subscriptions_;
    handler = c->on_connection_;
  }
  for (const auto& [filter, qos] : subs) mosquitto_subscribe(m, nullptr, filter.c_str(), qos);
  if (handler) handler(true);
}

void MqttClient::disconnectCallback(mosquitto*, void* self, int) {
  auto* c = static_cast<MqttClient*>(self);
  ConnectionHandler handler;
  {
    std::lock_guard lock(c->mutex_);
    if (!c->connected_) return;
    c->connected_ = false;
    handler = c->on_connection_;
  }
  if (handler) handler(false);
}

void MqttClient::messageCallback(mosquitto*, void* self, const mosquitto_message* msg) {
  auto* c = static_cast<MqttClient*>(self);
  MessageHandler handler;
  {
    std::lock_guard lock(c->mutex_);
    ++c->received_;
    handler = c->on_message_;
  }
  if (!handler || !msg->topic) return;
  handler(msg->topic, std::string(static_cast<const char*>(msg->payload), static_cast<std::size_t>(std::max(0, msg->payloadlen))));
}

}  // namespace agv::vda5050
