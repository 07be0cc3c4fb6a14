#pragma once

// One vehicle's loop as a VDA 5050 AGV (the vehicle side, agv-vehicle): orders and instant
// actions from the master control over MQTT are driven through the vehicle's own FleetVehicle
// interface (its D* Lite plans the way between released nodes: free navigation), and its state,
// visualization, connection and factsheet go back.
//
// Orders (section 6.6): a new order is taken when no order is active (its nodes are all passed,
// or it was cancelled or failed); an update (same orderId, higher orderUpdateId) must begin at
// the last base node and replaces the horizon; an equal orderUpdateId is ignored, a lower one
// refused (orderUpdateError), a malformed order refused (validationError), one with node or edge
// actions, nodes without positions or on another map refused (orderError); all with the
// order's topic, headerId, orderId and orderUpdateId as references. A node counts as passed when
// the vehicle is within its allowedDeviationXy (default 0.3 m); the last released node when the
// vehicle has arrived there. It never drives into the horizon. A node its planner cannot reach
// (an obstacle the master did not know) is passed by with a nodeSkipped warning, unless it is the
// order's last: that fails the order (noRouteError with the reason).
// Instant actions: cancelOrder, startPause, stopPause, stateRequest, factsheetRequest.
// State goes out on every event and every second while driving (every 30 s at the most when
// not), visualization at 10 Hz; connection ONLINE (retained, QoS 1) once connected, OFFLINE on
// a clean stop, CONNECTIONBROKEN as the last will.

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stop_token>
#include <string>
#include <thread>

#include "agv/vda5050/messages.hpp"
#include "agv/vda5050/mqtt.hpp"
#include "agv/vehicle/fleet_vehicle.hpp"

namespace agv::vda5050 {

struct AgvOptions {
  Identity identity;
  std::string map_id;  ///< positions in orders and state are in this map's frame (metres)
  FactsheetInfo factsheet;
  double node_tolerance_m = 0.3;  ///< a node is passed this near, unless its allowedDeviationXy says otherwise
  /// It drives towards the released node this far ahead along the nodes (or the end of the base),
  /// so that its own planner's way stays near the master's route, where traffic control holds
  /// the cells for it; a new such goal once the last one is nearer than half of this.
  double lookahead_m = 4.0;
  double state_interval_driving_s = 1.0;
  double state_interval_idle_s = 30.0;
  double visualization_interval_s = 0.1;
};

class Agv {
 public:
  struct Counters {
    std::uint64_t orders_accepted = 0, updates_accepted = 0, orders_rejected = 0, invalid_messages = 0;
    std::uint64_t instant_actions = 0, states_published = 0;
  };

  /// `mqtt`: the broker and client id; the last will is set here. The vehicle must be started.
  Agv(server::FleetVehicle& vehicle, MqttOptions mqtt, AgvOptions options);
  ~Agv();
  Agv(const Agv&) = delete;
  Agv& operator=(const Agv&) = delete;

  /// Connects (and keeps reconnecting) and starts publishing.
  void start();
  /// Publishes OFFLINE and disconnects cleanly. Idempotent.
  void stop();
  /// The state as it would be published now.
  State state() const;
  Counters counters() const;
  bool connected() const;

 private:
  void onMessage(const std::string& topic, const std::string& payload);
  void onConnection(bool up);
  void takeOrder(const Order& o);
  void takeInstantActions(const InstantActions& ia);
  void refuse(Error e);
  void run(const std::stop_token& stop);
  void stepLocked();
  void passFrontLocked();
  void driveLocked();
  State stateLocked() const;
  void publishStateLocked();
  void publishVisualizationLocked();
  void publishFactsheetLocked();
  void publishConnectionLocked(const char* state);
  /// Sends what the locked parts queued (publishing outside mutex_: the MQTT thread takes it).
  void flush();

  server::FleetVehicle& vehicle_;
  AgvOptions options_;
  std::unique_ptr<MqttClient> mqtt_;
  mutable std::mutex mutex_;
  // The order (under mutex_):
  std::string order_id_;
  std::uint32_t order_update_id_ = 0;
  std::vector<Node> nodes_;  ///< still to pass (base and horizon)
  std::vector<Edge> edges_;
  std::optional<Node> last_base_;  ///< the last released node of the order (where an update stitches)
  std::string last_node_id_;
  std::uint32_t last_node_sequence_id_ = 0;
  std::optional<planner::Pose2> last_node_pose_;
  bool failed_ = false;  ///< the vehicle could not reach a node: the order stops there
  std::optional<std::uint64_t> goal_;           ///< the vehicle's goal number for ...
  std::optional<std::uint32_t> goal_sequence_;  ///< ... the node of this sequenceId
  std::map<std::string, std::string> unreachable_;  ///< node ids of the order its goal failed at, why
  bool paused_ = false;
  std::vector<ActionState> action_states_;
  std::vector<Error> errors_;
  std::optional<std::string> cancel_running_, pause_running_;  ///< actionIds finished at standstill
  server::VehicleSnapshot snapshot_;
  bool dirty_ = true;  ///< an event: publish state now
  std::string published_signature_;  ///< driving and the errors, as last published
  bool factsheet_due_ = false;
  bool online_due_ = false;
  std::uint32_t state_header_ = 0, visualization_header_ = 0, connection_header_ = 0, factsheet_header_ = 0;
  std::chrono::steady_clock::time_point last_state_{}, last_visualization_{};
  struct Outgoing {
    std::string topic, payload;
    int qos = 0;
    bool retain = false;
  };
  std::vector<Outgoing> outbox_;
  Counters counters_;
  bool started_ = false;
  std::jthread thread_;
};

}  // namespace agv::vda5050
