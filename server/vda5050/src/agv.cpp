#include "agv/vda5050/agv.hpp"

#include <algorithm>
#include <cmath>

namespace agv::vda5050 {

namespace {

using Clock = std::chrono::steady_clock;

/// Below this speed the vehicle stands (driving false; a cancel or a pause is done).
constexpr double kStandingMs = 0.02;

std::vector<Reference> orderReferences(const Order& o) {
  return {{"topic", "order"},
          {"headerId", std::to_string(o.header_id)},
          {"orderId", o.order_id},
          {"orderUpdateId", std::to_string(o.order_update_id)}};
}

bool sameNode(const Node& a, const Node& b) { return a.id == b.id && a.sequence_id == b.sequence_id; }

}  // namespace

Agv::Agv(server::FleetVehicle& vehicle, MqttOptions mqtt, AgvOptions options) : vehicle_(vehicle), options_(std::move(options)) {
  const auto now = std::chrono::system_clock::now();
  mqtt.will = MqttWill{options_.identity.topic("connection"), encodeConnection(options_.identity, 0, "CONNECTIONBROKEN", now), 1, true};
  connection_header_ = 1;
  mqtt_ = std::make_unique<MqttClient>(std::move(mqtt));
  mqtt_->onMessage([this](const std::string& t, const std::string& p) { onMessage(t, p); });
  mqtt_->onConnection([this](bool up) { onConnection(up); });
  mqtt_->subscribe(options_.identity.topic("order"), 0);
  mqtt_->subscribe(options_.identity.topic("instantActions"), 0);
}

Agv::~Agv() { stop(); }

void Agv::start() {
  {
    std::lock_guard lock(mutex_);
    if (started_) return;
    started_ = true;
    snapshot_ = vehicle_.snapshot();
  }
  mqtt_->start();
  thread_ = std::jthread([this](const std::stop_token& st) { run(st); });
}

void Agv::stop() {
  {
    std::lock_guard lock(mutex_);
    if (!started_) return;
    started_ = false;
  }
  thread_ = {};
  {
    std::lock_guard lock(mutex_);
    publishConnectionLocked("OFFLINE");
  }
  flush();
  mqtt_->stop();
}

bool Agv::connected() const { return mqtt_->connected(); }

State Agv::state() const {
  std::lock_guard lock(mutex_);
  return stateLocked();
}

Agv::Counters Agv::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

void Agv::onConnection(bool up) {
  if (!up) return;
  std::lock_guard lock(mutex_);
  online_due_ = true;  // ONLINE, the factsheet and the state, from the loop's thread
}

void Agv::onMessage(const std::string& topic, const std::string& payload) {
  if (topic == options_.identity.topic("order")) {
    auto d = decodeOrder(payload);
    if (d.error) {
      refuse(std::move(*d.error));
    } else {
      takeOrder(*d.value);
    }
  } else if (topic == options_.identity.topic("instantActions")) {
    auto d = decodeInstantActions(payload);
    if (d.error) {
      refuse(std::move(*d.error));
    } else {
      takeInstantActions(*d.value);
    }
  }
  flush();
}

void Agv::refuse(Error e) {
  std::lock_guard lock(mutex_);
  ++counters_.invalid_messages;
  if (e.type != "validationError") ++counters_.orders_rejected;
  errors_.push_back(std::move(e));
  dirty_ = true;
}

void Agv::takeOrder(const Order& o) {
  // What this vehicle cannot do (section 6.6.4.2): node and edge actions, nodes it cannot place.
  for (const auto& n : o.nodes) {
    const auto refs = [&] {
      auto r = orderReferences(o);
      r.push_back({"nodeId", n.id});
      return r;
    };
    if (!n.position) {
      std::lock_guard lock(mutex_);
      ++counters_.orders_rejected;
      errors_.push_back({"orderError", "WARNING", "node '" + n.id + "' has no nodePosition: this vehicle navigates freely to positions", refs()});
      dirty_ = true;
      return;
    }
    if (n.position->map_id != options_.map_id) {
      std::lock_guard lock(mutex_);
      ++counters_.orders_rejected;
      errors_.push_back({"orderError", "WARNING",
                         "node '" + n.id + "' is on map '" + n.position->map_id + "', this vehicle on '" + options_.map_id + "'", refs()});
      dirty_ = true;
      return;
    }
    if (!n.actions.empty()) {
      std::lock_guard lock(mutex_);
      ++counters_.orders_rejected;
      auto r = refs();
      r.push_back({"actionId", n.actions[0].id});
      errors_.push_back({"orderError", "WARNING", "action '" + n.actions[0].type + "' of node '" + n.id + "' is not supported (no order actions)", r});
      dirty_ = true;
      return;
    }
  }
  for (const auto& e : o.edges) {
    if (!e.actions.empty()) {
      std::lock_guard lock(mutex_);
      ++counters_.orders_rejected;
      auto r = orderReferences(o);
      r.push_back({"edgeId", e.id});
      errors_.push_back({"orderError", "WARNING", "action '" + e.actions[0].type + "' of edge '" + e.id + "' is not supported (no order actions)", r});
      dirty_ = true;
      return;
    }
  }

  std::lock_guard lock(mutex_);
  if (cancel_running_) {
    ++counters_.orders_rejected;
    errors_.push_back({"orderError", "WARNING", "a cancelOrder is in progress: send the order once it has finished", orderReferences(o)});
    dirty_ = true;
    return;
  }
  const bool active = !nodes_.empty() && !failed_;
  const bool same = o.order_id == order_id_;
  if (same && o.order_update_id == order_update_id_) {  // sent again (our state came late): ignored
    dirty_ = true;
    return;
  }
  if (same && o.order_update_id < order_update_id_) {
    ++counters_.orders_rejected;
    errors_.push_back({"orderUpdateError", "WARNING",
                       "orderUpdateId " + std::to_string(o.order_update_id) + " is below the current " + std::to_string(order_update_id_),
                       orderReferences(o)});
    dirty_ = true;
    return;
  }
  // An update, or a new order while one is active: it must go on from the last base node.
  if (same || active) {
    if (!last_base_ || !sameNode(o.nodes[0], *last_base_)) {
      ++counters_.orders_rejected;
      const std::string expected = last_base_ ? "'" + last_base_->id + "' (sequenceId " + std::to_string(last_base_->sequence_id) + ")" : "none";
      errors_.push_back({"orderUpdateError", "WARNING",
                         std::string(same ? "the update" : "a new order while '" + order_id_ + "' is active") + " begins at '" +
                             o.nodes[0].id + "' (sequenceId " + std::to_string(o.nodes[0].sequence_id) + "), not at the last base node " + expected,
                         orderReferences(o)});
      dirty_ = true;
      return;
    }
    // The horizon goes; the update's base and horizon follow the stitching node.
    std::erase_if(nodes_, [](const Node& n) { return !n.released; });
    std::erase_if(edges_, [](const Edge& e) { return !e.released; });
    nodes_.insert(nodes_.end(), o.nodes.begin() + 1, o.nodes.end());
    edges_.insert(edges_.end(), o.edges.begin(), o.edges.end());
    order_id_ = o.order_id;
    order_update_id_ = o.order_update_id;
    failed_ = false;
    ++counters_.updates_accepted;
  } else {
    // A new order: the last one's states go (section 6.10.6), and the errors about orders.
    order_id_ = o.order_id;
    order_update_id_ = o.order_update_id;
    nodes_ = o.nodes;
    edges_ = o.edges;
    action_states_.clear();
    failed_ = false;
    goal_.reset();
    goal_sequence_.reset();
    unreachable_.clear();
    ++counters_.orders_accepted;
  }
  std::erase_if(errors_, [](const Error& e) {
    return e.type == "validationError" || e.type == "orderError" || e.type == "orderUpdateError" || e.type == "noRouteError" ||
           e.type == "noOrderToCancel" || e.type == "nodeSkipped";
  });
  last_base_.reset();
  for (const auto& n : nodes_) {
    if (n.released) last_base_ = n;
  }
  if (!last_base_) last_base_ = o.nodes[0];
  dirty_ = true;
  // The first node where the vehicle stands is passed at once; elsewhere it is driven to.
  if (!nodes_.empty() && goal_sequence_ != nodes_.front().sequence_id) {
    const Node& first = nodes_.front();
    const double tol = first.position->allowed_deviation_xy.value_or(0.0) > 0 ? *first.position->allowed_deviation_xy : options_.node_tolerance_m;
    const auto snap = vehicle_.snapshot();
    if (std::hypot(snap.pose.x - first.position->x, snap.pose.y - first.position->y) <= tol) passFrontLocked();
  }
}

void Agv::takeInstantActions(const InstantActions& ia) {
  std::lock_guard lock(mutex_);
  for (const Action& a : ia.actions) {
    ++counters_.instant_actions;
    ActionState st{a.id, a.type, "FINISHED", ""};
    if (a.type == "cancelOrder") {
      if ((nodes_.empty() && edges_.empty()) || cancel_running_) {  // none, or being cancelled already
        st.status = "FAILED";
        st.result = "no order to cancel";
        errors_.push_back({"noOrderToCancel", "WARNING", "cancelOrder: there is no active order",
                           {{"topic", "instantActions"}, {"actionId", a.id}, {"actionType", a.type}}});
      } else {
        // It stops; once it stands the order's nodes and edges go and cancelOrder is FINISHED in
        // the same state (section 6.6.3: the master sees the order end by the cancel).
        vehicle_.halt();
        goal_.reset();
        goal_sequence_.reset();
        st.status = "RUNNING";
        cancel_running_ = a.id;
      }
    } else if (a.type == "startPause") {
      vehicle_.setPaused(true);
      paused_ = true;
      st.status = "RUNNING";
      pause_running_ = a.id;
    } else if (a.type == "stopPause") {
      vehicle_.setPaused(false);
      paused_ = false;
      st.result = "resumed";
    } else if (a.type == "stateRequest") {
      st.result = "state sent";
    } else if (a.type == "factsheetRequest") {
      factsheet_due_ = true;
      st.result = "factsheet sent";
    } else {
      st.status = "FAILED";
      st.result = "not supported";
      errors_.push_back({"instantActionError", "WARNING", "instant action '" + a.type + "' is not supported",
                         {{"topic", "instantActions"}, {"actionId", a.id}, {"actionType", a.type}}});
    }
    std::erase_if(action_states_, [&](const ActionState& x) { return x.id == a.id; });
    action_states_.push_back(std::move(st));
  }
  dirty_ = true;
}

void Agv::passFrontLocked() {
  const Node n = nodes_.front();
  nodes_.erase(nodes_.begin());
  if (!edges_.empty() && edges_.front().end_node_id == n.id && edges_.front().sequence_id < n.sequence_id) edges_.erase(edges_.begin());
  last_node_id_ = n.id;
  last_node_sequence_id_ = n.sequence_id;
  last_node_pose_ = planner::Pose2{n.position->x, n.position->y, n.position->theta.value_or(0.0)};
  if (goal_sequence_ == n.sequence_id) {
    goal_.reset();
    goal_sequence_.reset();
  }
  dirty_ = true;
}

void Agv::driveLocked() {
  if (nodes_.empty() || failed_ || paused_ || cancel_running_) return;
  // Free navigation between released nodes: the vehicle drives on its own planner's way to the
  // released node lookahead_m ahead along the nodes (or the end of the base), and the nodes
  // before it count as passed once it comes within their deviation of one of them or past them
  // (it never drives into the horizon). A goal a few nodes ahead keeps its way near the master's
  // route, which traffic control has claimed for it: a goal at the far end of a long base let it
  // take another aisle.
  std::size_t end = 0;
  while (end + 1 < nodes_.size() && nodes_[end + 1].released) ++end;
  if (!nodes_[0].released) return;  // the base is done: it waits for an update
  const auto tolerance = [&](const Node& n) {
    return n.position->allowed_deviation_xy.value_or(0.0) > 0 ? *n.position->allowed_deviation_xy : options_.node_tolerance_m;
  };
  const auto near = [&](const Node& n) {
    return std::hypot(snapshot_.pose.x - n.position->x, snapshot_.pose.y - n.position->y) <= tolerance(n);
  };
  const auto dist = [](double ax, double ay, double bx, double by) { return std::hypot(ax - bx, ay - by); };
  // Near a later node: every one before it is passed.
  for (std::size_t k = end; k-- > 0;) {
    if (near(nodes_[k])) {
      for (std::size_t i = 0; i <= k; ++i) passFrontLocked();
      end -= k + 1;
      break;
    }
  }
  // Past the next node on the way to the one after it (nearer to that than the node is, having
  // come by within 1.5 m): passed too, in order (its own planner cuts corners and goes round
  // what the master did not know).
  while (end > 0) {
    const NodePosition& f = *nodes_[0].position;
    const NodePosition& n = *nodes_[1].position;
    const bool past = dist(snapshot_.pose.x, snapshot_.pose.y, n.x, n.y) < dist(f.x, f.y, n.x, n.y) &&
                      dist(snapshot_.pose.x, snapshot_.pose.y, f.x, f.y) < 1.5;
    if (!past) break;
    passFrontLocked();
    --end;
  }
  // A node found unreachable on the way (the goal there failed while nodes before it were still
  // to pass) is passed by once the vehicle has come as far as it could: a warning naming it, the
  // master told where its map is wrong. A base whose end it was waits for the update.
  while (end + 1 < nodes_.size() && unreachable_.count(nodes_[0].id) != 0) {
    const std::string id = nodes_[0].id;
    errors_.push_back({"nodeSkipped", "WARNING", "node '" + id + "' passed by: " + unreachable_[id], {{"nodeId", id}}});
    unreachable_.erase(id);
    passFrontLocked();
    if (end == 0) return;
    --end;
  }
  // The goal stays while it is a node ahead more than half the lookahead away (the base growing
  // node by node does not make a new goal every round); nearer, it moves on to the node the
  // lookahead reaches.
  std::size_t at = 0;
  for (double along = dist(snapshot_.pose.x, snapshot_.pose.y, nodes_[0].position->x, nodes_[0].position->y);
       at < end && along < options_.lookahead_m; ++at) {
    along += dist(nodes_[at].position->x, nodes_[at].position->y, nodes_[at + 1].position->x, nodes_[at + 1].position->y);
  }
  if (goal_ && goal_sequence_) {
    for (std::size_t i = 0; i <= end; ++i) {
      if (nodes_[i].sequence_id == *goal_sequence_) {
        const bool far = dist(snapshot_.pose.x, snapshot_.pose.y, nodes_[i].position->x, nodes_[i].position->y) > options_.lookahead_m / 2;
        if (far || i == end || i >= at) at = i;
      }
    }
  }
  // Never beyond a node found unreachable: first as far as the one before it.
  for (std::size_t i = 1; i <= at; ++i) {
    if (unreachable_.count(nodes_[i].id) != 0) {
      at = i - 1;
      break;
    }
  }
  end = at;
  const Node target = nodes_[end];
  const NodePosition& p = *target.position;
  const bool order_end = end + 1 == nodes_.size();
  if (goal_sequence_ == target.sequence_id && goal_) {
    const server::GoalResult r = vehicle_.goalResult();
    if (r.goal != *goal_) return;
    if (r.arrived) {
      for (std::size_t i = 0; i <= end; ++i) passFrontLocked();
      return;
    }
    if (!r.failed) return;
    if (!order_end) {
      // The node cannot be reached (an obstacle the master's map does not know, on the node or
      // round it). With nodes before it still to pass, the vehicle drives on as far as the one
      // before it; the next one, it counts as passed by with a warning (as the loop above does
      // once it gets that far), and without a base beyond it waits where it stands for the update.
      goal_.reset();
      goal_sequence_.reset();
      unreachable_[target.id] = r.reason;
      if (end > 0) return;
      errors_.push_back({"nodeSkipped", "WARNING", "node '" + target.id + "' passed by: " + r.reason, {{"nodeId", target.id}}});
      unreachable_.erase(target.id);
      passFrontLocked();
      return;
    }
    failed_ = true;
    errors_.push_back({"noRouteError", "WARNING", "node '" + target.id + "' not reached: " + r.reason,
                       {{"orderId", order_id_}, {"orderUpdateId", std::to_string(order_update_id_)}, {"nodeId", target.id}}});
    goal_.reset();
    goal_sequence_.reset();
    dirty_ = true;
    return;
  }
  // The heading at the node: its own theta, else the way on to the next node, else the way there.
  double theta = 0.0;
  if (p.theta) {
    theta = *p.theta;
  } else if (!order_end && nodes_[end + 1].position) {
    theta = std::atan2(nodes_[end + 1].position->y - p.y, nodes_[end + 1].position->x - p.x);
  } else {
    const planner::Point2 from = end > 0 ? planner::Point2{nodes_[end - 1].position->x, nodes_[end - 1].position->y}
                                         : planner::Point2{snapshot_.pose.x, snapshot_.pose.y};
    theta = std::hypot(p.x - from.x, p.y - from.y) > 0.05 ? std::atan2(p.y - from.y, p.x - from.x) : snapshot_.pose.theta;
  }
  goal_ = vehicle_.goTo({p.x, p.y, theta});
  goal_sequence_ = target.sequence_id;
}

void Agv::stepLocked() {
  snapshot_ = vehicle_.snapshot();
  const bool standing = std::abs(snapshot_.speed_m_s) < kStandingMs;
  const auto finish = [&](std::optional<std::string>& running) {
    if (!running || !standing) return;
    for (auto& a : action_states_) {
      if (a.id == *running) a.status = "FINISHED";
    }
    running.reset();
    dirty_ = true;
  };
  if (cancel_running_ && standing) {
    nodes_.clear();
    edges_.clear();
    failed_ = false;
  }
  finish(cancel_running_);
  if (paused_) finish(pause_running_);
  driveLocked();
}

State Agv::stateLocked() const {
  State s;
  s.header_id = state_header_;
  s.order_id = order_id_;
  s.order_update_id = order_update_id_;
  s.last_node_id = last_node_id_;
  s.last_node_sequence_id = last_node_sequence_id_;
  s.node_states = nodes_;
  s.edge_states = edges_;
  s.paused = paused_;
  s.driving = std::abs(snapshot_.speed_m_s) >= kStandingMs;
  // Near the end of the base with a horizon beyond: ask for more (section 6.10.3).
  s.new_base_request = !nodes_.empty() && !failed_ && std::any_of(nodes_.begin(), nodes_.end(), [](const Node& n) { return !n.released; }) &&
                       std::count_if(nodes_.begin(), nodes_.end(), [](const Node& n) { return n.released; }) <= 1;
  if (last_node_pose_) s.distance_since_last_node = std::hypot(snapshot_.pose.x - last_node_pose_->x, snapshot_.pose.y - last_node_pose_->y);
  AgvPosition pos;
  pos.x = snapshot_.pose.x;
  pos.y = snapshot_.pose.y;
  pos.theta = std::remainder(snapshot_.pose.theta, 2 * M_PI);
  pos.map_id = options_.map_id;
  pos.initialized = snapshot_.localized;
  pos.localization_score = snapshot_.localized ? std::clamp(1.0 - snapshot_.position_sigma_m / 0.5, 0.0, 1.0) : 0.0;
  pos.deviation_range_m = snapshot_.position_sigma_m;
  s.agv_position = pos;
  s.vx = snapshot_.speed_m_s;
  s.action_states = action_states_;
  s.battery_charge = 80.0;  // no battery readings: "good" (section 6.10.6)
  s.errors = errors_;
  if (snapshot_.state == "error") s.errors.push_back({"vehicleError", "FATAL", snapshot_.error.empty() ? "the vehicle is in error" : snapshot_.error, {}});
  if (snapshot_.state == "offline") s.errors.push_back({"deviceError", "FATAL", "a device link is down (lms151 " + snapshot_.lms151 + ", nav200 " +
                                                                                    snapshot_.nav200 + ", motor " + snapshot_.motor + ")", {}});
  for (const auto& a : snapshot_.alarms) s.errors.push_back({"alarm", "WARNING", a.code + ": " + a.message, {}});
  return s;
}

void Agv::publishStateLocked() {
  State s = stateLocked();
  published_signature_ = s.driving ? "d" : "s";
  for (const auto& e : s.errors) published_signature_ += "|" + e.type + ":" + e.description;
  outbox_.push_back({options_.identity.topic("state"), encodeState(options_.identity, s, std::chrono::system_clock::now()), 0, false});
  ++state_header_;
  ++counters_.states_published;
  last_state_ = Clock::now();
  dirty_ = false;
}

void Agv::publishVisualizationLocked() {
  const State s = stateLocked();
  outbox_.push_back({options_.identity.topic("visualization"),
                     encodeVisualization(options_.identity, visualization_header_++, s, std::chrono::system_clock::now()), 0, false});
  last_visualization_ = Clock::now();
}

void Agv::publishFactsheetLocked() {
  outbox_.push_back({options_.identity.topic("factsheet"),
                     encodeFactsheet(options_.identity, factsheet_header_++, options_.factsheet, std::chrono::system_clock::now()), 0, true});
  factsheet_due_ = false;
}

void Agv::publishConnectionLocked(const char* state) {
  outbox_.push_back({options_.identity.topic("connection"),
                     encodeConnection(options_.identity, connection_header_++, state, std::chrono::system_clock::now()), 1, true});
}

void Agv::flush() {
  std::vector<Outgoing> out;
  {
    std::lock_guard lock(mutex_);
    out.swap(outbox_);
  }
  for (const auto& m : out) mqtt_->publish(m.topic, m.payload, m.qos, m.retain);
}

void Agv::run(const std::stop_token& stop) {
  while (!stop.stop_requested()) {
    {
      std::lock_guard lock(mutex_);
      if (online_due_ && mqtt_->connected()) {
        online_due_ = false;
        publishConnectionLocked("ONLINE");
        factsheet_due_ = true;
        dirty_ = true;
      }
      stepLocked();
      const auto now = Clock::now();
      const bool driving = std::abs(snapshot_.speed_m_s) >= kStandingMs;
      const double since_state = std::chrono::duration<double>(now - last_state_).count();
      if (factsheet_due_) publishFactsheetLocked();
      // Errors coming or going and driving starting or stopping are events too (section 6.10).
      const State now_state = stateLocked();
      std::string signature = now_state.driving ? "d" : "s";
      for (const auto& e : now_state.errors) signature += "|" + e.type + ":" + e.description;
      if (signature != published_signature_) dirty_ = true;
      if (dirty_ || since_state >= (driving ? options_.state_interval_driving_s : options_.state_interval_idle_s)) publishStateLocked();
      if (std::chrono::duration<double>(now - last_visualization_).count() >= options_.visualization_interval_s) publishVisualizationLocked();
    }
    flush();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

}  // namespace agv::vda5050
