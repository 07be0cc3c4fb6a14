#include "agv/vda5050/messages.hpp"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace agv::vda5050 {

using nlohmann::json;

std::string Identity::topic(std::string_view leaf) const {
  return interface_name + "/" + major_version + "/" + manufacturer + "/" + serial_number + "/" + std::string(leaf);
}

std::string isoTimestamp(std::chrono::system_clock::time_point t) {
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
  const std::time_t s = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour,
                tm.tm_min, tm.tm_sec, static_cast<int>(ms % 1000));
  return buf;
}

namespace {

/// A field that is missing or of the wrong kind: what, where.
struct Invalid : std::runtime_error {
  using std::runtime_error::runtime_error;
};

const json& need(const json& j, const char* key, const std::string& where) {
  if (!j.is_object()) throw Invalid(where + ": expected an object");
  const auto it = j.find(key);
  if (it == j.end()) throw Invalid(where + (where.empty() ? "" : ".") + key + ": missing");
  return *it;
}

std::string path(const std::string& where, const char* key) { return where.empty() ? key : where + "." + key; }

std::string str(const json& j, const char* key, const std::string& where) {
  const json& v = need(j, key, where);
  if (!v.is_string()) throw Invalid(path(where, key) + ": expected a string");
  return v.get<std::string>();
}

std::uint32_t uint(const json& j, const char* key, const std::string& where) {
  const json& v = need(j, key, where);
  if (!v.is_number_integer() || v.get<std::int64_t>() < 0 || v.get<std::int64_t>() > 0xffffffffLL) {
    throw Invalid(path(where, key) + ": expected an integer from 0 to 4294967295");
  }
  return static_cast<std::uint32_t>(v.get<std::int64_t>());
}

double num(const json& j, const char* key, const std::string& where) {
  const json& v = need(j, key, where);
  if (!v.is_number() || !std::isfinite(v.get<double>())) throw Invalid(path(where, key) + ": expected a number");
  return v.get<double>();
}

std::optional<double> optNum(const json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) return std::nullopt;
  return num(j, key, where);
}

bool boolean(const json& j, const char* key, const std::string& where) {
  const json& v = need(j, key, where);
  if (!v.is_boolean()) throw Invalid(path(where, key) + ": expected true or false");
  return v.get<bool>();
}

const json& array(const json& j, const char* key, const std::string& where) {
  const json& v = need(j, key, where);
  if (!v.is_array()) throw Invalid(path(where, key) + ": expected an array");
  return v;
}

std::string oneOf(const json& j, const char* key, const std::string& where, std::initializer_list<const char*> values) {
  const std::string s = str(j, key, where);
  for (const char* v : values) {
    if (s == v) return s;
  }
  std::string list;
  for (const char* v : values) list += (list.empty() ? "" : ", ") + std::string(v);
  throw Invalid(path(where, key) + ": '" + s + "' is not one of " + list);
}

Action action(const json& j, const std::string& where, bool instant) {
  Action a;
  a.id = str(j, "actionId", where);
  // The shipped instantActions schema names the type actionName; the released text actionType.
  a.type = instant && !j.contains("actionType") && j.contains("actionName") ? str(j, "actionName", where) : str(j, "actionType", where);
  a.blocking = oneOf(j, "blockingType", where, {"NONE", "SOFT", "HARD"});
  if (j.contains("actionParameters")) {
    const json& ps = array(j, "actionParameters", where);
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const std::string w = where + ".actionParameters[" + std::to_string(i) + "]";
      const json& v = need(ps[i], "value", w);
      if (v.is_object() || v.is_null()) throw Invalid(w + ".value: expected an array, boolean, number or string");
      a.parameters.emplace_back(str(ps[i], "key", w), v.is_string() ? v.get<std::string>() : v.dump());
    }
  }
  return a;
}

std::vector<Action> actions(const json& j, const std::string& where) {
  std::vector<Action> out;
  const json& a = array(j, "actions", where);
  for (std::size_t i = 0; i < a.size(); ++i) out.push_back(action(a[i], where + ".actions[" + std::to_string(i) + "]", false));
  return out;
}

NodePosition nodePosition(const json& j, const std::string& where) {
  NodePosition p;
  p.x = num(j, "x", where);
  p.y = num(j, "y", where);
  p.theta = optNum(j, "theta", where);
  if (p.theta && std::abs(*p.theta) > M_PI + 1e-9) throw Invalid(where + ".theta: outside [-pi, pi]");
  p.allowed_deviation_xy = optNum(j, "allowedDeviationXy", where);
  if (!p.allowed_deviation_xy) p.allowed_deviation_xy = optNum(j, "allowedDeviationXY", where);
  if (p.allowed_deviation_xy && *p.allowed_deviation_xy < 0) throw Invalid(where + ".allowedDeviationXy: below 0");
  p.allowed_deviation_theta = optNum(j, "allowedDeviationTheta", where);
  p.map_id = str(j, "mapId", where);
  return p;
}

/// The header's readable parts as references of an error about the message.
std::vector<Reference> headerReferences(const json& j, const char* topic) {
  std::vector<Reference> r{{"topic", topic}};
  if (!j.is_object()) return r;
  if (j.contains("headerId") && j["headerId"].is_number_integer()) r.push_back({"headerId", std::to_string(j["headerId"].get<std::int64_t>())});
  if (j.contains("orderId") && j["orderId"].is_string()) r.push_back({"orderId", j["orderId"].get<std::string>()});
  if (j.contains("orderUpdateId") && j["orderUpdateId"].is_number_integer()) {
    r.push_back({"orderUpdateId", std::to_string(j["orderUpdateId"].get<std::int64_t>())});
  }
  return r;
}

void header(const json& j) {
  uint(j, "headerId", "");
  str(j, "timestamp", "");
  str(j, "version", "");
  str(j, "manufacturer", "");
  str(j, "serialNumber", "");
}

template <typename T, typename F>
Decoded<T> decode(std::string_view payload, const char* topic, F read) {
  Decoded<T> out;
  json j = json::parse(payload, nullptr, false);
  if (j.is_discarded()) {
    out.error = Error{"validationError", "WARNING", std::string(topic) + ": not valid JSON", {{"topic", topic}}};
    return out;
  }
  try {
    out.value = read(j);
  } catch (const Invalid& e) {
    out.error = Error{"validationError", "WARNING", std::string(topic) + ": " + e.what(), headerReferences(j, topic)};
  } catch (const json::exception& e) {
    out.error = Error{"validationError", "WARNING", std::string(topic) + ": " + e.what(), headerReferences(j, topic)};
  }
  return out;
}

json header(const Identity& id, std::uint32_t header_id, std::chrono::system_clock::time_point now) {
  return {{"headerId", header_id},
          {"timestamp", isoTimestamp(now)},
          {"version", id.version},
          {"manufacturer", id.manufacturer},
          {"serialNumber", id.serial_number}};
}

json encode(const Action& a) {
  json j = {{"actionId", a.id}, {"actionType", a.type}, {"blockingType", a.blocking}};
  if (!a.parameters.empty()) {
    json ps = json::array();
    for (const auto& [k, v] : a.parameters) ps.push_back({{"key", k}, {"value", v}});
    j["actionParameters"] = ps;
  }
  return j;
}

json encodeActions(const std::vector<Action>& as) {
  json a = json::array();
  for (const auto& x : as) a.push_back(encode(x));
  return a;
}

json encodeReferences(const std::vector<Reference>& refs) {
  json a = json::array();
  for (const auto& r : refs) a.push_back({{"referenceKey", r.key}, {"referenceValue", r.value}});
  return a;
}

/// agvPosition and velocity (state and visualization have them alike).
void positionAndVelocity(const json& j, State& s) {
  if (j.contains("agvPosition")) {
    const json& p = j["agvPosition"];
    AgvPosition a;
    a.x = num(p, "x", "agvPosition");
    a.y = num(p, "y", "agvPosition");
    a.theta = num(p, "theta", "agvPosition");
    a.map_id = str(p, "mapId", "agvPosition");
    a.initialized = boolean(p, "positionInitialized", "agvPosition");
    a.localization_score = optNum(p, "localizationScore", "agvPosition").value_or(0.0);
    a.deviation_range_m = optNum(p, "deviationRange", "agvPosition").value_or(0.0);
    s.agv_position = a;
  }
  if (j.contains("velocity")) {
    const json& v = j["velocity"];
    s.vx = optNum(v, "vx", "velocity").value_or(0.0);
    s.vy = optNum(v, "vy", "velocity").value_or(0.0);
    s.omega = optNum(v, "omega", "velocity").value_or(0.0);
  }
}

}  // namespace

Decoded<Order> decodeOrder(std::string_view payload) {
  return decode<Order>(payload, "order", [](const json& j) {
    header(j);
    Order o;
    o.header_id = uint(j, "headerId", "");
    o.order_id = str(j, "orderId", "");
    if (o.order_id.empty()) throw Invalid("orderId: empty");
    o.order_update_id = uint(j, "orderUpdateId", "");
    if (j.contains("zoneSetId")) o.zone_set_id = str(j, "zoneSetId", "");
    const json& nodes = array(j, "nodes", "");
    const json& edges = array(j, "edges", "");
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      const std::string w = "nodes[" + std::to_string(i) + "]";
      Node n;
      n.id = str(nodes[i], "nodeId", w);
      n.sequence_id = uint(nodes[i], "sequenceId", w);
      n.released = boolean(nodes[i], "released", w);
      if (nodes[i].contains("nodePosition")) n.position = nodePosition(nodes[i]["nodePosition"], w + ".nodePosition");
      n.actions = actions(nodes[i], w);
      o.nodes.push_back(std::move(n));
    }
    for (std::size_t i = 0; i < edges.size(); ++i) {
      const std::string w = "edges[" + std::to_string(i) + "]";
      Edge e;
      e.id = str(edges[i], "edgeId", w);
      e.sequence_id = uint(edges[i], "sequenceId", w);
      e.released = boolean(edges[i], "released", w);
      e.start_node_id = str(edges[i], "startNodeId", w);
      e.end_node_id = str(edges[i], "endNodeId", w);
      e.max_speed = optNum(edges[i], "maxSpeed", w);
      e.actions = actions(edges[i], w);
      o.edges.push_back(std::move(e));
    }
    // The structure of section 6.6.1: nodes and edges alternate (sequenceIds n, n+1, n+2, ...),
    // each edge joins its neighbours, the base (released) comes first and holds the first node.
    if (o.nodes.empty()) throw Invalid("nodes: an order has at least one node");
    if (o.edges.size() + 1 != o.nodes.size()) {
      throw Invalid("edges: " + std::to_string(o.edges.size()) + " edges for " + std::to_string(o.nodes.size()) +
                    " nodes (one fewer than the nodes)");
    }
    if (!o.nodes[0].released) throw Invalid("nodes[0].released: the first node must be released");
    for (std::size_t i = 0; i < o.edges.size(); ++i) {
      const std::string w = "edges[" + std::to_string(i) + "]";
      const Edge& e = o.edges[i];
      if (e.sequence_id != o.nodes[i].sequence_id + 1 || o.nodes[i + 1].sequence_id != e.sequence_id + 1) {
        throw Invalid(w + ".sequenceId: " + std::to_string(e.sequence_id) + " does not lie between its nodes' " +
                      std::to_string(o.nodes[i].sequence_id) + " and " + std::to_string(o.nodes[i + 1].sequence_id));
      }
      if (e.start_node_id != o.nodes[i].id || e.end_node_id != o.nodes[i + 1].id) {
        throw Invalid(w + ": joins '" + e.start_node_id + "' to '" + e.end_node_id + "', not its neighbours '" + o.nodes[i].id +
                      "' and '" + o.nodes[i + 1].id + "'");
      }
      if (e.released && !(o.nodes[i].released && o.nodes[i + 1].released)) {
        throw Invalid(w + ".released: a released edge between nodes of the horizon");
      }
      if (!e.released && o.nodes[i + 1].released) throw Invalid("nodes[" + std::to_string(i + 1) + "].released: a released node after the horizon");
    }
    return o;
  });
}

Decoded<InstantActions> decodeInstantActions(std::string_view payload) {
  return decode<InstantActions>(payload, "instantActions", [](const json& j) {
    header(j);
    InstantActions ia;
    ia.header_id = uint(j, "headerId", "");
    const char* key = j.contains("instantActions") ? "instantActions" : "actions";
    const json& a = array(j, key, "");
    for (std::size_t i = 0; i < a.size(); ++i) ia.actions.push_back(action(a[i], std::string(key) + "[" + std::to_string(i) + "]", true));
    return ia;
  });
}

Decoded<State> decodeState(std::string_view payload) {
  return decode<State>(payload, "state", [](const json& j) {
    header(j);
    State s;
    s.header_id = uint(j, "headerId", "");
    s.timestamp = str(j, "timestamp", "");
    s.order_id = str(j, "orderId", "");
    s.order_update_id = uint(j, "orderUpdateId", "");
    s.last_node_id = str(j, "lastNodeId", "");
    s.last_node_sequence_id = uint(j, "lastNodeSequenceId", "");
    s.driving = boolean(j, "driving", "");
    if (j.contains("paused")) s.paused = boolean(j, "paused", "");
    if (j.contains("newBaseRequest")) s.new_base_request = boolean(j, "newBaseRequest", "");
    s.operating_mode = oneOf(j, "operatingMode", "", {"AUTOMATIC", "SEMIAUTOMATIC", "MANUAL", "SERVICE", "TEACHIN"});
    const json& ns = array(j, "nodeStates", "");
    for (std::size_t i = 0; i < ns.size(); ++i) {
      const std::string w = "nodeStates[" + std::to_string(i) + "]";
      Node n;
      n.id = str(ns[i], "nodeId", w);
      n.sequence_id = uint(ns[i], "sequenceId", w);
      n.released = boolean(ns[i], "released", w);
      s.node_states.push_back(std::move(n));
    }
    const json& es = array(j, "edgeStates", "");
    for (std::size_t i = 0; i < es.size(); ++i) {
      const std::string w = "edgeStates[" + std::to_string(i) + "]";
      Edge e;
      e.id = str(es[i], "edgeId", w);
      e.sequence_id = uint(es[i], "sequenceId", w);
      e.released = boolean(es[i], "released", w);
      s.edge_states.push_back(std::move(e));
    }
    positionAndVelocity(j, s);
    const json& as = array(j, "actionStates", "");
    for (std::size_t i = 0; i < as.size(); ++i) {
      const std::string w = "actionStates[" + std::to_string(i) + "]";
      ActionState a;
      a.id = str(as[i], "actionId", w);
      a.status = str(as[i], "actionStatus", w);
      if (as[i].contains("actionType")) a.type = str(as[i], "actionType", w);
      if (as[i].contains("resultDescription")) a.result = str(as[i], "resultDescription", w);
      s.action_states.push_back(std::move(a));
    }
    const json& b = need(j, "batteryState", "");
    s.battery_charge = num(b, "batteryCharge", "batteryState");
    s.charging = boolean(b, "charging", "batteryState");
    const json& errs = array(j, "errors", "");
    for (std::size_t i = 0; i < errs.size(); ++i) {
      const std::string w = "errors[" + std::to_string(i) + "]";
      Error e;
      e.type = str(errs[i], "errorType", w);
      e.level = oneOf(errs[i], "errorLevel", w, {"WARNING", "FATAL"});
      if (errs[i].contains("errorDescription")) e.description = str(errs[i], "errorDescription", w);
      if (errs[i].contains("errorReferences")) {
        const json& refs = array(errs[i], "errorReferences", w);
        for (std::size_t k = 0; k < refs.size(); ++k) {
          const std::string wr = w + ".errorReferences[" + std::to_string(k) + "]";
          e.references.push_back({str(refs[k], "referenceKey", wr), str(refs[k], "referenceValue", wr)});
        }
      }
      s.errors.push_back(std::move(e));
    }
    const json& safety = need(j, "safetyState", "");
    s.e_stop = oneOf(safety, "eStop", "safetyState", {"AUTOACK", "MANUAL", "REMOTE", "NONE"});
    s.field_violation = boolean(safety, "fieldViolation", "safetyState");
    return s;
  });
}

State decodeVisualization(std::string_view payload) {
  State s;
  const json j = json::parse(payload, nullptr, false);
  if (!j.is_object()) return s;
  try {
    positionAndVelocity(j, s);
  } catch (const Invalid&) {
    s.agv_position.reset();
  }
  return s;
}

Decoded<std::string> decodeConnection(std::string_view payload) {
  return decode<std::string>(payload, "connection", [](const json& j) {
    return oneOf(j, "connectionState", "", {"ONLINE", "OFFLINE", "CONNECTIONBROKEN"});
  });
}

std::string encodeOrder(const Identity& id, const Order& o, std::chrono::system_clock::time_point now) {
  json j = header(id, o.header_id, now);
  j["orderId"] = o.order_id;
  j["orderUpdateId"] = o.order_update_id;
  if (o.zone_set_id) j["zoneSetId"] = *o.zone_set_id;
  json nodes = json::array(), edges = json::array();
  for (const auto& n : o.nodes) {
    json jn = {{"nodeId", n.id}, {"sequenceId", n.sequence_id}, {"released", n.released}, {"actions", encodeActions(n.actions)}};
    if (n.position) {
      const auto& p = *n.position;
      json jp = {{"x", p.x}, {"y", p.y}, {"mapId", p.map_id}};
      if (p.theta) jp["theta"] = *p.theta;
      if (p.allowed_deviation_xy) jp["allowedDeviationXy"] = *p.allowed_deviation_xy;
      if (p.allowed_deviation_theta) jp["allowedDeviationTheta"] = *p.allowed_deviation_theta;
      jn["nodePosition"] = jp;
    }
    nodes.push_back(jn);
  }
  for (const auto& e : o.edges) {
    json je = {{"edgeId", e.id},           {"sequenceId", e.sequence_id}, {"released", e.released},
               {"startNodeId", e.start_node_id}, {"endNodeId", e.end_node_id},  {"actions", encodeActions(e.actions)}};
    if (e.max_speed) je["maxSpeed"] = *e.max_speed;
    edges.push_back(je);
  }
  j["nodes"] = nodes;
  j["edges"] = edges;
  return j.dump();
}

std::string encodeInstantActions(const Identity& id, const InstantActions& ia, std::chrono::system_clock::time_point now) {
  json j = header(id, ia.header_id, now);
  j["instantActions"] = encodeActions(ia.actions);
  return j.dump();
}

namespace {

json position(const AgvPosition& p) {
  json j = {{"x", p.x}, {"y", p.y}, {"theta", p.theta}, {"mapId", p.map_id}, {"positionInitialized", p.initialized},
            {"localizationScore", std::clamp(p.localization_score, 0.0, 1.0)}};
  if (p.deviation_range_m > 0) j["deviationRange"] = p.deviation_range_m;
  return j;
}

}  // namespace

std::string encodeState(const Identity& id, const State& s, std::chrono::system_clock::time_point now) {
  json j = header(id, s.header_id, now);
  j["orderId"] = s.order_id;
  j["orderUpdateId"] = s.order_update_id;
  j["lastNodeId"] = s.last_node_id;
  j["lastNodeSequenceId"] = s.last_node_sequence_id;
  json nodes = json::array(), edges = json::array();
  for (const auto& n : s.node_states) {
    json jn = {{"nodeId", n.id}, {"sequenceId", n.sequence_id}, {"released", n.released}};
    // The state schema wants a theta with a nodePosition: a node the order gave none has none here.
    if (n.position && n.position->theta) {
      jn["nodePosition"] = {{"x", n.position->x}, {"y", n.position->y}, {"theta", *n.position->theta}, {"mapId", n.position->map_id}};
    }
    nodes.push_back(jn);
  }
  for (const auto& e : s.edge_states) edges.push_back({{"edgeId", e.id}, {"sequenceId", e.sequence_id}, {"released", e.released}});
  j["nodeStates"] = nodes;
  j["edgeStates"] = edges;
  j["driving"] = s.driving;
  j["paused"] = s.paused;
  j["newBaseRequest"] = s.new_base_request;
  j["distanceSinceLastNode"] = s.distance_since_last_node;
  j["operatingMode"] = s.operating_mode;
  if (s.agv_position) j["agvPosition"] = position(*s.agv_position);
  j["velocity"] = {{"vx", s.vx}, {"vy", s.vy}, {"omega", s.omega}};
  json actions = json::array();
  for (const auto& a : s.action_states) {
    json ja = {{"actionId", a.id}, {"actionStatus", a.status}};
    if (!a.type.empty()) ja["actionType"] = a.type;
    if (!a.result.empty()) ja["resultDescription"] = a.result;
    actions.push_back(ja);
  }
  j["actionStates"] = actions;
  j["batteryState"] = {{"batteryCharge", s.battery_charge}, {"charging", s.charging}};
  json errors = json::array();
  for (const auto& e : s.errors) {
    json je = {{"errorType", e.type}, {"errorLevel", e.level}};
    if (!e.description.empty()) je["errorDescription"] = e.description;
    if (!e.references.empty()) je["errorReferences"] = encodeReferences(e.references);
    errors.push_back(je);
  }
  j["errors"] = errors;
  j["information"] = json::array();
  j["safetyState"] = {{"eStop", s.e_stop}, {"fieldViolation", s.field_violation}};
  return j.dump();
}

std::string encodeVisualization(const Identity& id, std::uint32_t header_id, const State& s, std::chrono::system_clock::time_point now) {
  json j = header(id, header_id, now);
  if (s.agv_position) j["agvPosition"] = position(*s.agv_position);
  j["velocity"] = {{"vx", s.vx}, {"vy", s.vy}, {"omega", s.omega}};
  return j.dump();
}

std::string encodeConnection(const Identity& id, std::uint32_t header_id, std::string_view state, std::chrono::system_clock::time_point now) {
  json j = header(id, header_id, now);
  j["connectionState"] = state;
  return j.dump();
}

std::string encodeFactsheet(const Identity& id, std::uint32_t header_id, const FactsheetInfo& f, std::chrono::system_clock::time_point now) {
  json j = header(id, header_id, now);
  j["typeSpecification"] = {{"seriesName", f.series_name},
                            {"seriesDescription", "agvd vehicle loop: D* Lite free navigation, NAV200 reflector positioning"},
                            {"agvKinematic", "DIFF"},
                            {"agvClass", "CARRIER"},
                            {"maxLoadMass", 0},
                            {"localizationTypes", {"REFLECTOR"}},
                            {"navigationTypes", {"AUTONOMOUS"}}};
  j["physicalParameters"] = {{"speedMin", 0.0},
                             {"speedMax", f.speed_max_m_s},
                             {"accelerationMax", f.acceleration_max},
                             {"decelerationMax", f.deceleration_max},
                             {"heightMin", f.height_m},
                             {"heightMax", f.height_m},
                             {"width", f.width_m},
                             {"length", f.length_m}};
  j["protocolLimits"] = {{"maxStringLens", {{"msgLen", 1 << 20}, {"idLen", 128}, {"idNumericalOnly", false}}},
                         {"maxArrayLens", {{"order.nodes", 1000}, {"order.edges", 999}}},
                         {"timing", {{"minOrderInterval", 0.1}, {"minStateInterval", 0.1}, {"defaultStateInterval", 1.0},
                                     {"visualizationInterval", 0.1}}}};
  const auto supported = [](std::initializer_list<const char*> types, const char* scope) {
    json a = json::array();
    for (const char* t : types) {
      a.push_back({{"actionType", t}, {"actionScopes", {scope}}});
    }
    return a;
  };
  j["protocolFeatures"] = {{"optionalParameters", json::array({{{"parameter", "order.nodes.nodePosition.allowedDeviationXy"}, {"support", "SUPPORTED"}},
                                                               {{"parameter", "order.edges.maxSpeed"}, {"support", "SUPPORTED"}}})},
                           {"agvActions", supported({"cancelOrder", "startPause", "stopPause", "stateRequest", "factsheetRequest"}, "INSTANT")}};
  j["agvGeometry"] = {{"envelopes2d", json::array({{{"set", "footprint"},
                                                    {"polygonPoints", json::array({{{"x", f.length_m / 2}, {"y", f.width_m / 2}},
                                                                                   {{"x", -f.length_m / 2}, {"y", f.width_m / 2}},
                                                                                   {{"x", -f.length_m / 2}, {"y", -f.width_m / 2}},
                                                                                   {{"x", f.length_m / 2}, {"y", -f.width_m / 2}}})}}})}};
  j["loadSpecification"] = {{"loadPositions", json::array()}};
  return j.dump();
}

}  // namespace agv::vda5050
