// VDA 5050 messages: orders read with the structure rules of section 6.6.1 and refused with the
// field that is wrong; state written and read back; both instant-action spellings read.
#include <catch2/catch.hpp>

#include <chrono>
#include <string>

#include "agv/vda5050/messages.hpp"

using namespace agv::vda5050;

namespace {

const std::string kHeader = R"("headerId": 3, "timestamp": "2026-12-17T12:00:00.000Z", "version": "2.0.0", "manufacturer": "m", "serialNumber": "s")";

std::string order(const std::string& nodes, const std::string& edges) {
  return "{" + kHeader + R"(, "orderId": "o", "orderUpdateId": 2, "nodes": )" + nodes + R"(, "edges": )" + edges + "}";
}

std::string node(const std::string& id, int seq, bool released = true) {
  return R"({"nodeId": ")" + id + R"(", "sequenceId": )" + std::to_string(seq) + R"(, "released": )" + (released ? "true" : "false") +
         R"(, "nodePosition": {"x": 1.5, "y": 2, "mapId": "site"}, "actions": []})";
}

std::string edge(const std::string& a, const std::string& b, int seq, bool released = true) {
  return R"({"edgeId": "e", "sequenceId": )" + std::to_string(seq) + R"(, "released": )" + (released ? "true" : "false") +
         R"(, "startNodeId": ")" + a + R"(", "endNodeId": ")" + b + R"(", "actions": []})";
}

std::string refusal(const std::string& text) {
  const auto d = decodeOrder(text);
  REQUIRE_FALSE(d.value);
  REQUIRE(d.error);
  CHECK(d.error->type == "validationError");
  return d.error->description;
}

}  // namespace

TEST_CASE("vda5050: an order of base and horizon is read whole") {
  const auto d = decodeOrder(order("[" + node("a", 0) + "," + node("b", 2) + "," + node("c", 4, false) + "]",
                                   "[" + edge("a", "b", 1) + "," + edge("b", "c", 3, false) + "]"));
  REQUIRE(d.value);
  CHECK(d.value->order_id == "o");
  CHECK(d.value->order_update_id == 2);
  CHECK(d.value->header_id == 3);
  REQUIRE(d.value->nodes.size() == 3);
  CHECK(d.value->nodes[1].position->x == 1.5);
  CHECK(d.value->nodes[1].position->map_id == "site");
  CHECK_FALSE(d.value->nodes[2].released);
  CHECK(d.value->edges[1].start_node_id == "b");
}

TEST_CASE("vda5050: malformed orders are refused with the field and the order's references") {
  CHECK(refusal("{nope").find("not valid JSON") != std::string::npos);
  CHECK(refusal("{" + kHeader + R"(, "orderId": "o", "orderUpdateId": 2, "nodes": "a", "edges": []})").find("nodes: expected an array") !=
        std::string::npos);
  CHECK(refusal(order("[]", "[]")).find("at least one node") != std::string::npos);
  CHECK(refusal(order("[" + node("a", 0) + "," + node("b", 2) + "]", "[]")).find("one fewer than the nodes") != std::string::npos);
  CHECK(refusal(order("[" + node("a", 0) + "," + node("b", 2) + "]", "[" + edge("a", "b", 5) + "]")).find("edges[0].sequenceId") !=
        std::string::npos);
  CHECK(refusal(order("[" + node("a", 0) + "," + node("b", 2) + "]", "[" + edge("a", "x", 1) + "]")).find("not its neighbours") !=
        std::string::npos);
  CHECK(refusal(order("[" + node("a", 0) + "," + node("b", 2, false) + "," + node("c", 4) + "]",
                      "[" + edge("a", "b", 1, false) + "," + edge("b", "c", 3, false) + "]"))
            .find("a released node after the horizon") != std::string::npos);
  CHECK(refusal(order(R"([{"nodeId": "a", "sequenceId": 0, "released": true, "nodePosition": {"x": 1, "y": 2}, "actions": []}])", "[]"))
            .find("nodes[0].nodePosition.mapId: missing") != std::string::npos);
  const auto d = decodeOrder(order("[]", "[]"));
  REQUIRE(d.error);
  bool order_ref = false, update_ref = false;
  for (const auto& r : d.error->references) {
    order_ref = order_ref || (r.key == "orderId" && r.value == "o");
    update_ref = update_ref || (r.key == "orderUpdateId" && r.value == "2");
  }
  CHECK(order_ref);
  CHECK(update_ref);
}

TEST_CASE("vda5050: instant actions in the released text's form and the shipped schema's") {
  const auto released = decodeInstantActions("{" + kHeader + R"(, "instantActions": [{"actionId": "1", "actionType": "startPause", "blockingType": "HARD"}]})");
  REQUIRE(released.value);
  CHECK(released.value->actions.at(0).type == "startPause");
  const auto shipped = decodeInstantActions("{" + kHeader + R"(, "actions": [{"actionId": "2", "actionName": "cancelOrder", "blockingType": "NONE"}]})");
  REQUIRE(shipped.value);
  CHECK(shipped.value->actions.at(0).type == "cancelOrder");
  const auto bad = decodeInstantActions("{" + kHeader + R"(, "instantActions": [{"actionId": "3", "actionType": "x", "blockingType": "MAYBE"}]})");
  REQUIRE(bad.error);
  CHECK(bad.error->description.find("blockingType: 'MAYBE' is not one of NONE, SOFT, HARD") != std::string::npos);
}

TEST_CASE("vda5050: a state written is read back as written") {
  Identity id;
  id.manufacturer = "m";
  id.serial_number = "s";
  CHECK(id.topic("state") == "uagv/v2/m/s/state");
  State s;
  s.header_id = 7;
  s.order_id = "o";
  s.order_update_id = 1;
  s.last_node_id = "a";
  s.last_node_sequence_id = 2;
  Node n;
  n.id = "b";
  n.sequence_id = 4;
  n.released = false;
  s.node_states.push_back(n);
  s.driving = true;
  s.agv_position = AgvPosition{1.0, 2.0, 0.5, "site", true, 0.9, 0.02};
  s.vx = 0.7;
  s.action_states.push_back({"x", "cancelOrder", "FINISHED", "done"});
  s.errors.push_back({"orderError", "WARNING", "why", {{"orderId", "o"}}});
  const auto back = decodeState(encodeState(id, s, std::chrono::system_clock::now()));
  REQUIRE(back.value);
  const State& r = *back.value;
  CHECK(r.header_id == 7);
  CHECK(r.last_node_sequence_id == 2);
  REQUIRE(r.node_states.size() == 1);
  CHECK_FALSE(r.node_states[0].released);
  CHECK(r.driving);
  CHECK(r.agv_position->theta == 0.5);
  CHECK(r.agv_position->localization_score == Approx(0.9));
  CHECK(r.vx == 0.7);
  CHECK(r.action_states.at(0).result == "done");
  CHECK(r.errors.at(0).references.at(0).value == "o");
  const State v = decodeVisualization(encodeVisualization(id, 1, s, std::chrono::system_clock::now()));
  REQUIRE(v.agv_position);
  CHECK(v.agv_position->deviation_range_m == Approx(0.02));
  CHECK(decodeConnection(encodeConnection(id, 1, "ONLINE", std::chrono::system_clock::now())).value == std::optional<std::string>("ONLINE"));
  CHECK(isoTimestamp(std::chrono::system_clock::time_point(std::chrono::milliseconds(1797500000123))) == "2026-12-17T09:33:20.123Z");
}
