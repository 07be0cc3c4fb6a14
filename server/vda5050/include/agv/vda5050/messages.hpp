#pragma once

// VDA 5050 2.0.0 messages as plain records, and their JSON on the wire (messages.cpp is the one
// translation unit with nlohmann/json here). Field names follow the 2.0.0 JSON schemas
// (shared/data/vda5050-2.0.0/json_schemas); where the shipped instantActions schema and the
// released 2.0.0 text differ (`actions`/`actionName` against `instantActions`/`actionType`), both
// are read and the released form is written.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace agv::vda5050 {

/// Who a message is about, and the topics of that vehicle (section 6.3:
/// interfaceName/majorVersion/manufacturer/serialNumber/topic).
struct Identity {
  std::string interface_name = "uagv";
  std::string major_version = "v2";
  std::string version = "2.0.0";
  std::string manufacturer;
  std::string serial_number;
  std::string topic(std::string_view leaf) const;
};

/// ISO 8601 UTC with milliseconds, e.g. "2026-12-17T12:00:00.125Z".
std::string isoTimestamp(std::chrono::system_clock::time_point t);

struct Reference {
  std::string key, value;
};

/// An error as the state reports it (errorType, errorLevel WARNING | FATAL, description,
/// references).
struct Error {
  std::string type;
  std::string level = "WARNING";
  std::string description;
  std::vector<Reference> references;
};

struct NodePosition {
  double x = 0, y = 0;
  std::optional<double> theta;
  std::optional<double> allowed_deviation_xy, allowed_deviation_theta;
  std::string map_id;
};

struct Action {
  std::string id, type, blocking = "NONE";
  std::vector<std::pair<std::string, std::string>> parameters;  ///< key, value as JSON text
};

struct Node {
  std::string id;
  std::uint32_t sequence_id = 0;
  bool released = true;
  std::optional<NodePosition> position;
  std::vector<Action> actions;
};

struct Edge {
  std::string id;
  std::uint32_t sequence_id = 0;
  bool released = true;
  std::string start_node_id, end_node_id;
  std::optional<double> max_speed;
  std::vector<Action> actions;
};

struct Order {
  std::uint32_t header_id = 0;
  std::string order_id;
  std::uint32_t order_update_id = 0;
  std::optional<std::string> zone_set_id;
  std::vector<Node> nodes;
  std::vector<Edge> edges;
};

struct InstantActions {
  std::uint32_t header_id = 0;
  std::vector<Action> actions;
};

struct ActionState {
  std::string id, type, status;  ///< WAITING | INITIALIZING | RUNNING | FINISHED | FAILED
  std::string result;            ///< resultDescription, empty: left out
};

struct AgvPosition {
  double x = 0, y = 0, theta = 0;
  std::string map_id;
  bool initialized = false;
  double localization_score = 0.0;
  double deviation_range_m = 0.0;
};

struct State {
  std::uint32_t header_id = 0;
  std::string timestamp;  ///< as received (decodeState); written fresh by encodeState
  std::string order_id;
  std::uint32_t order_update_id = 0;
  std::string last_node_id;
  std::uint32_t last_node_sequence_id = 0;
  std::vector<Node> node_states;  ///< nodeId, sequenceId, released, nodePosition (theta filled)
  std::vector<Edge> edge_states;  ///< edgeId, sequenceId, released
  bool driving = false;
  bool paused = false;
  bool new_base_request = false;
  double distance_since_last_node = 0.0;
  std::string operating_mode = "AUTOMATIC";
  std::optional<AgvPosition> agv_position;
  double vx = 0, vy = 0, omega = 0;
  std::vector<ActionState> action_states;
  double battery_charge = 100.0;
  bool charging = false;
  std::vector<Error> errors;
  std::string e_stop = "NONE";
  bool field_violation = false;
};

/// What the factsheet says of a vehicle (the rest of its fields are written as this AGV is).
struct FactsheetInfo {
  std::string series_name = "agvd";
  double speed_max_m_s = 1.0;
  double acceleration_max = 0.8, deceleration_max = 0.8;
  double length_m = 0.8, width_m = 0.6, height_m = 0.4;
};

/// A message read from the wire, or why it was refused: `error` is a validationError (not JSON,
/// a required field missing or of the wrong type, an enum value unknown) with the topic and,
/// where they were readable, the headerId, orderId and orderUpdateId as references.
template <typename T>
struct Decoded {
  std::optional<T> value;
  std::optional<Error> error;
};

Decoded<Order> decodeOrder(std::string_view payload);
Decoded<InstantActions> decodeInstantActions(std::string_view payload);
Decoded<State> decodeState(std::string_view payload);
/// A visualization message (every field optional): the agvPosition and velocity it carries, as
/// a State with only those (agv_position empty when absent or unreadable).
State decodeVisualization(std::string_view payload);
/// The connectionState of a connection message (ONLINE, OFFLINE, CONNECTIONBROKEN).
Decoded<std::string> decodeConnection(std::string_view payload);

std::string encodeOrder(const Identity& id, const Order& order, std::chrono::system_clock::time_point now);
std::string encodeInstantActions(const Identity& id, const InstantActions& actions, std::chrono::system_clock::time_point now);
std::string encodeState(const Identity& id, const State& state, std::chrono::system_clock::time_point now);
std::string encodeVisualization(const Identity& id, std::uint32_t header_id, const State& state,
                                std::chrono::system_clock::time_point now);
std::string encodeConnection(const Identity& id, std::uint32_t header_id, std::string_view connection_state,
                             std::chrono::system_clock::time_point now);
std::string encodeFactsheet(const Identity& id, std::uint32_t header_id, const FactsheetInfo& info,
                            std::chrono::system_clock::time_point now);

}  // namespace agv::vda5050
