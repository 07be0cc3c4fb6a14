#pragma once

// agvd as VDA 5050 master control: each VDA 5050 AGV of the site is one of the fleet's vehicles
// (a FleetVehicle), driven by orders over MQTT.
//
// A goal becomes an order: the way there is planned on the site's map and cut into nodes about
// `node_spacing_m` apart (the first where the vehicle is, the last the goal with its heading);
// the base is released only as far as traffic control has claimed the vehicle's way (its stop
// point), the rest goes as horizon, and order updates extend the base as the claim grows. The
// vehicle navigates freely between nodes. Pause and resume are startPause/stopPause, a halt is
// cancelOrder, and a goal while another order runs cancels that first. The vehicle's state
// becomes its snapshot (pose, speed, driving, errors), its errors referencing the order fail the
// goal with their text, and it is offline on CONNECTIONBROKEN or OFFLINE or when neither state nor
// visualization came for `offline_after_s`.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <stop_token>
#include <string>
#include <thread>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"
#include "agv/vda5050/messages.hpp"
#include "agv/vda5050/mqtt.hpp"
#include "agv/vehicle/fleet_vehicle.hpp"

namespace agv::vda5050 {

struct MasterOptions {
  std::string interface_name = "uagv";
  std::string map_id;            ///< the site map's name: nodes are placed on it
  planner::OccupancyGrid grid;   ///< the site's inflated map: the way to a goal is planned on it
  double node_spacing_m = 1.0;
  double offline_after_s = 10.0;
  double resend_after_s = 3.0;   ///< an order the state does not show by then is sent again
};

struct MasterCounters {
  std::uint64_t states = 0, visualizations = 0, invalid_messages = 0;
  std::uint64_t orders_sent = 0, order_updates_sent = 0, instant_actions_sent = 0, rejections = 0;
  std::uint64_t obstacles_learned = 0;  ///< nodes vehicles could not reach, blocked in the master's map
};

class MasterControl;

/// One VDA 5050 AGV as the fleet sees it. Thread-safe.
class Vda5050Vehicle final : public server::FleetVehicle {
 public:
  Vda5050Vehicle(MasterControl& master, std::string id, Identity identity, double length_m, double width_m);

  const std::string& id() const override { return id_; }
  std::uint64_t goTo(const planner::Pose2& goal) override;
  void halt() override;
  void setPaused(bool paused) override;
  bool paused() const override;
  std::optional<std::string> resetError() override;
  server::GoalResult goalResult() const override;
  server::VehicleSnapshot snapshot() const override;
  bool online() const override;
  std::vector<planner::CellChange> takeChanges() override { return {}; }
  void setListener(std::function<void()> listener) override;
  void setTraffic(std::optional<planner::Point2> stop_at, std::vector<planner::IgnoredBox> others,
                  std::vector<planner::Cell> obstacles) override;

  const Identity& identity() const { return identity_; }

 private:
  friend class MasterControl;
  struct Goal {
    std::uint64_t seq = 0;
    planner::Pose2 pose;
    std::string order_id;
    std::uint32_t update_id = 0;
    std::vector<Node> nodes;
    std::vector<double> along;        ///< each node's arc length along `path`
    std::vector<planner::Point2> path;
    std::size_t released = 0;         ///< nodes released so far (sent)
    bool sent = false, seen = false;  ///< sent; shown by the vehicle's state
    std::chrono::steady_clock::time_point sent_at{};
  };
  /// Plans the way to `pose` as goal `seq` (dropped when another goal came meanwhile).
  void plan(std::uint64_t seq, const planner::Pose2& pose);
  void onState(const State& s);
  void onVisualization(const State& s);
  void onConnection(const std::string& state);
  /// Sends what is due (called by the master's thread).
  void tick();
  void notify();
  std::size_t releasableLocked() const;
  Order orderLocked(std::size_t first, std::size_t released) const;
  void finishLocked(bool arrived, std::string reason);
  void cancelRunningLocked();

  MasterControl& master_;
  std::string id_;
  Identity identity_;
  double length_m_, width_m_;
  mutable std::mutex mutex_;
  std::optional<State> state_;
  std::chrono::steady_clock::time_point last_seen_{};
  std::string connection_ = "UNKNOWN";
  std::optional<Goal> goal_;
  std::uint64_t goal_seq_ = 0;
  server::GoalResult result_;
  bool paused_ = false, pause_due_ = false;
  bool cancel_due_ = false;
  std::optional<std::string> cancel_pending_;  ///< a cancelOrder sent, not yet finished
  std::chrono::steady_clock::time_point cancel_sent_at_{};
  std::string cancel_order_;  ///< the order the cancel is for
  std::uint64_t cancels_ = 0, instants_ = 0, orders_ = 0;
  std::set<std::string> skipped_;  ///< nodes it reported passed by (their obstacles learned)
  bool replan_due_ = false;
  std::optional<planner::Point2> stop_at_;
  bool traffic_known_ = false;
  bool heard_ = false;  ///< a connection or visualization message came: it is there
  std::chrono::steady_clock::time_point state_requested_{};
  std::function<void()> listener_;
};

/// The master control: one MQTT client for all VDA 5050 vehicles of the site.
class MasterControl {
 public:
  MasterControl(MqttOptions mqtt, MasterOptions options);
  ~MasterControl();
  MasterControl(const MasterControl&) = delete;
  MasterControl& operator=(const MasterControl&) = delete;

  /// A vehicle (before start()); the master owns it.
  Vda5050Vehicle& add(std::string id, Identity identity, double length_m = 0.8, double width_m = 0.6);
  void start();
  void stop();
  MasterCounters counters() const;
  bool connected() const { return mqtt_.connected(); }
  const MasterOptions& options() const { return options_; }
  /// This master's run, in its order ids (vehicle-session-goal-order): a vehicle that still holds
  /// an order of an earlier run of agvd does not take a new one for an update of it.
  const std::string& session() const { return session_; }

 private:
  friend class Vda5050Vehicle;
  void onMessage(const std::string& topic, const std::string& payload);
  /// False when not sent (no broker now): the vehicle tries again.
  bool publishOrder(const Identity& id, Order order, bool update);
  bool publishInstant(const Identity& id, const std::string& type, const std::string& action_id);
  void count(std::uint64_t MasterCounters::*field);
  std::vector<planner::Point2> plan(const planner::Pose2& from, const planner::Pose2& to) const;
  /// An obstacle at `at` (a node a vehicle could not reach, coming from `from`): it and the way
  /// across it are blocked for the ways planned after, except round `vehicle`, where the vehicle
  /// that reported it stands.
  void learnObstacle(planner::Point2 at, planner::Point2 from, planner::Point2 vehicle);

  MasterOptions options_;
  std::string session_;
  MqttClient mqtt_;
  std::vector<std::unique_ptr<Vda5050Vehicle>> vehicles_;
  std::map<std::string, Vda5050Vehicle*> by_topic_;  ///< "manufacturer/serialNumber" -> vehicle
  mutable std::mutex mutex_;
  MasterCounters counters_;
  std::map<std::string, std::uint32_t> headers_;  ///< per vehicle and topic
  planner::OccupancyGrid grid_;  ///< options_.grid and the obstacles learned (under mutex_)
  std::jthread thread_;
};

}  // namespace agv::vda5050
